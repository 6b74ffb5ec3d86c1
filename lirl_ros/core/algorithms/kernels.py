"""Kernels as objects that return their value and their hyperparameter gradients.

SE-ARD is Levine's GPIRL kernel: k(x, x') = beta * exp(-1/2 sum_k lambda_k (x_k - x'_k)^2), with
the toolkit's "noise on positions": every entry of a cross-covariance K(X, Y), and every
off-diagonal entry of K(X, X), is multiplied by exp(-1/2 * position_noise * sum_k lambda_k)
(position_noise = 2 sigma^2 = 1e-2). Hyperparameters live in log space, theta = (log beta,
log lambda_1..F), and each kernel declares them (``hyperparameters``: name, bounds, size), as
scikit-learn's kernels do, so an optimiser's bounds come from the kernel it fits. With ``bias``
(a constant kernel c added to every entry, un-noised, scikit-learn's ConstantKernel + RBF) theta
ends with log c: the GP then learns a constant level of the reward, and a prediction far from
every inducing row goes to that level instead of to 0 (docs/lirl.md, 'A learned level').

The leveraged kernel of the LIRL paper multiplies any such kernel by cos(pi/2 |l - l'|) of the
two inputs' leverages (proficiencies). It has no hyperparameters of its own.

Gradients come two ways: dense d K / d theta (``eval_gradient=True``, for tests and small
problems) and ``contract_gradient(W)`` = sum_ij W_ij dK_ij / d theta computed with matrix
products, which is what the optimiser uses: O(n m F) flops and no n x m x F array.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

__all__ = [
    "Hyperparameter",
    "LeveragedKernel",
    "SquaredExponentialARD",
    "fold_matrix",
    "leverage_correlation",
]

POSITION_NOISE = 1e-2
#: The toolkit's starting hyperparameters: beta = 5, every lambda = 1.
INITIAL_BETA = 5.0
INITIAL_LAMBDA = 1.0
#: Bounds on log beta and on each log lambda: far outside anything a fit reaches, they only
#: stop overflow.
LOG_BETA_BOUNDS = (-12.0, 12.0)
LOG_LAMBDA_BOUNDS = (-15.0, 8.0)
#: The constant kernel's starting variance (beta's: the level may move as far as the reward)
#: and the bounds on its log.
INITIAL_BIAS = 5.0
LOG_BIAS_BOUNDS = (-12.0, 12.0)


@dataclass(frozen=True)
class Hyperparameter:
    """One (log-space) hyperparameter of a kernel: its name, its bounds and how many values it
    has, in the order of the kernel's theta."""

    name: str
    bounds: tuple[float, float]
    size: int = 1


@dataclass
class SquaredExponentialARD:
    """beta * exp(-1/2 sum_k lambda_k d_k^2) with the toolkit's fixed noise on positions."""

    beta: float
    lambdas: np.ndarray
    position_noise: float = POSITION_NOISE
    #: The constant kernel's variance c (None: no constant part, theta without log c).
    bias: float | None = None

    def __post_init__(self) -> None:
        self.lambdas = np.asarray(self.lambdas, dtype=np.float64).ravel()

    @classmethod
    def from_theta(
        cls, theta: np.ndarray, position_noise: float = POSITION_NOISE,
        width: int | None = None,
    ) -> SquaredExponentialARD:
        """The kernel of log hyperparameters theta; with `width` (the features), a theta one
        longer than 1 + width ends with log c (the constant part)."""
        theta = np.asarray(theta, dtype=np.float64)
        if width is not None and len(theta) == width + 2:
            return cls(float(np.exp(theta[0])), np.exp(theta[1:-1]), position_noise,
                       float(np.exp(theta[-1])))
        return cls(float(np.exp(theta[0])), np.exp(theta[1:]), position_noise)

    @classmethod
    def initial(cls, width: int, position_noise: float = POSITION_NOISE,
                bias: bool = False) -> SquaredExponentialARD:
        """The toolkit's starting kernel on `width` features (with a constant part: bias)."""
        return cls(INITIAL_BETA, np.full(width, INITIAL_LAMBDA), position_noise,
                   INITIAL_BIAS if bias else None)

    @property
    def theta(self) -> np.ndarray:
        """Log hyperparameters (log beta, log lambda_1..F, and log c with a constant part)."""
        tail = [] if self.bias is None else [np.log(self.bias)]
        return np.concatenate([[np.log(self.beta)], np.log(self.lambdas), tail])

    @property
    def hyperparameters(self) -> tuple[Hyperparameter, ...]:
        """What theta holds, in order: log beta, one log lambda per feature, then log c."""
        own = (
            Hyperparameter("log_beta", LOG_BETA_BOUNDS),
            Hyperparameter("log_lambda", LOG_LAMBDA_BOUNDS, len(self.lambdas)),
        )
        return own if self.bias is None else (*own, Hyperparameter("log_bias", LOG_BIAS_BOUNDS))

    def bounds(self) -> list[tuple[float, float]]:
        """(low, high) of each entry of theta, from the declared hyperparameters."""
        return [h.bounds for h in self.hyperparameters for _ in range(h.size)]

    def noise_factor(self) -> float:
        return float(np.exp(-0.5 * self.position_noise * self.lambdas.sum()))

    def __call__(
        self, x: np.ndarray, y: np.ndarray | None = None, eval_gradient: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """K(x, y) (or K(x, x) with an un-noised diagonal); with eval_gradient, also dK/dtheta."""
        symmetric = y is None
        y = x if symmetric else y
        # sum_k lambda_k (x_k - y_k)^2 = x^2 . lambda + y^2 . lambda - 2 x diag(lambda) y^T,
        # built in place (an optimiser calls this at every evaluation).
        kernel = x @ (self.lambdas[:, None] * y.T)
        kernel *= -2.0
        kernel += ((x * x) @ self.lambdas)[:, None]
        kernel += ((y * y) @ self.lambdas)[None, :]
        np.maximum(kernel, 0.0, out=kernel)
        kernel *= -0.5
        np.exp(kernel, out=kernel)
        kernel *= self.beta * self.noise_factor()
        if symmetric:
            np.fill_diagonal(kernel, self.beta)
        if not eval_gradient:
            if self.bias is not None:
                kernel += self.bias
            return kernel
        diff2 = (x[:, None, :] - y[None, :, :]) ** 2
        noise = np.full(kernel.shape, self.position_noise)
        if symmetric:
            np.fill_diagonal(noise, 0.0)
        d_lambda = kernel[:, :, None] * (-0.5 * (diff2 + noise[:, :, None])) * self.lambdas
        parts = [kernel[:, :, None].copy(), d_lambda]
        if self.bias is not None:
            parts.append(np.full(kernel.shape + (1,), self.bias))
            kernel += self.bias
        return kernel, np.concatenate(parts, axis=2)

    def contract_gradient(
        self,
        weights: np.ndarray,
        kernel: np.ndarray,
        x: np.ndarray,
        y: np.ndarray | None = None,
    ) -> np.ndarray:
        """sum_ij weights_ij dK_ij/dtheta for every theta, given K = self(x, y) already computed.

        Uses sum_ij W_ij (x_ik - y_jk)^2 = (W 1) . x_k^2 + (W^T 1) . y_k^2 - 2 x_k . (W y)_k.
        """
        symmetric = y is None
        y = x if symmetric else y
        # The constant part's gradient is c sum W; the rest sees the SE part of K alone.
        wk = weights * (kernel if self.bias is None else kernel - self.bias)
        d_log_beta = wk.sum()
        distance_term = (
            wk.sum(axis=1) @ (x * x)
            + wk.sum(axis=0) @ (y * y)
            - 2.0 * ((x.T @ wk) * y.T).sum(axis=1)
        )
        noise_total = d_log_beta - (np.trace(wk) if symmetric else 0.0)
        d_lambda = -0.5 * (distance_term + self.position_noise * noise_total)
        tail = [] if self.bias is None else [self.bias * float(np.sum(weights))]
        return np.concatenate([[d_log_beta], d_lambda * self.lambdas, tail])

    def contract_gradient_nested(
        self,
        cross_weights: np.ndarray,
        block_weights: np.ndarray,
        kernel_xy: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        y_rows: np.ndarray,
        fold: sp.csr_matrix,
    ) -> np.ndarray:
        """Gradient of sum(C * K(x, u)) + sum(B * K(u, u)) from K(x, y) alone.

        The points u may repeat inputs; y = x[y_rows] are the distinct ones and fold (from
        ``fold_matrix``) maps each u_j to its y. K(x, u) is K(x, y)[:, columns] and K(u, u)
        is K(x, y)[y_rows][:, columns] except its un-noised diagonal, so both weight matrices
        fold onto the x-by-y grid and contract in one pass over distinct inputs only (an
        optimiser's K_ru and K_uu, the inducing inputs among the rows).
        """
        weights = np.asarray((fold @ cross_weights.T).T)
        weights[y_rows] += fold @ (fold @ block_weights.T).T  # fold B fold^T
        gradient = self.contract_gradient(weights, kernel_xy, x, y)
        # The pass above treated K(u, u)'s diagonal as noised cross entries beta * noise.
        diagonal = float(np.trace(block_weights))
        noised = self.beta * self.noise_factor() * diagonal
        gradient[0] += self.beta * diagonal - noised
        gradient[1:1 + len(self.lambdas)] += 0.5 * self.position_noise * noised * self.lambdas
        return gradient

    def contract_gradient_inducing(
        self, block_weights: np.ndarray, kernel_yy: np.ndarray, y: np.ndarray, fold: sp.csr_matrix
    ) -> np.ndarray:
        """Gradient of sum(B * K(u, u)) from kernel_yy = self(y, y) (every entry noised) of the
        distinct inducing inputs y: the K(u, u) half of contract_gradient_nested, on its own."""
        weights = np.asarray(fold @ (fold @ block_weights.T).T)
        gradient = self.contract_gradient(weights, kernel_yy, y, y)
        diagonal = float(np.trace(block_weights))
        noised = self.beta * self.noise_factor() * diagonal
        gradient[0] += self.beta * diagonal - noised
        gradient[1:1 + len(self.lambdas)] += 0.5 * self.position_noise * noised * self.lambdas
        return gradient


def fold_matrix(columns: np.ndarray, n_columns: int) -> sp.csr_matrix:
    """n_columns x len(columns) 0/1 matrix summing entries j into columns[j] (kept per fit)."""
    columns = np.asarray(columns, dtype=np.int64)
    ones = np.ones(len(columns))
    return sp.csr_matrix((ones, (columns, np.arange(len(columns)))), shape=(n_columns, len(columns)))


def leverage_correlation(leverage_x: np.ndarray, leverage_y: np.ndarray) -> np.ndarray:
    """cos(pi/2 |l - l'|): how the reward of a proficiency-l demonstrator relates to l'."""
    lx = np.asarray(leverage_x, dtype=np.float64).ravel()
    ly = np.asarray(leverage_y, dtype=np.float64).ravel()
    return np.cos(0.5 * np.pi * np.abs(lx[:, None] - ly[None, :]))


@dataclass
class LeveragedKernel:
    """cos(pi/2 |l - l'|) * base(x, x'): the leveraged GP kernel (PSD for any leverages)."""

    base: SquaredExponentialARD

    @property
    def theta(self) -> np.ndarray:
        return self.base.theta

    @property
    def hyperparameters(self) -> tuple[Hyperparameter, ...]:
        """The base kernel's: the leverage correlation has none of its own."""
        return self.base.hyperparameters

    def bounds(self) -> list[tuple[float, float]]:
        return self.base.bounds()

    def __call__(
        self,
        x: np.ndarray,
        leverage_x: np.ndarray,
        y: np.ndarray | None = None,
        leverage_y: np.ndarray | None = None,
        eval_gradient: bool = False,
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        correlation = leverage_correlation(leverage_x, leverage_x if y is None else leverage_y)
        if not eval_gradient:
            return correlation * self.base(x, y)
        kernel, gradient = self.base(x, y, eval_gradient=True)
        return correlation * kernel, correlation[:, :, None] * gradient
