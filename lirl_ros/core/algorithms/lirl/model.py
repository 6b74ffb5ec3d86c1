"""A fitted leveraged GP reward: predictions and variances at any features and leverage."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from lirl_ros.core.algorithms.kernels import POSITION_NOISE, LeveragedKernel, SquaredExponentialARD
from lirl_ros.core.algorithms.lirl import linalg
from lirl_ros.core.algorithms.lirl.inducing import (
    checked_multiplicity,
    duplicate_diagonal,
    unique_rows,
)

__all__ = ["LIRLModel", "same_reward_outputs"]


@dataclass
class LIRLModel:
    """A fitted leveraged GP reward: inducing inputs and outputs, and kernel hyperparameters."""

    inducing_states: np.ndarray
    inducing_features: np.ndarray
    inducing_leverage: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    position_noise: float = POSITION_NOISE
    #: How many visited states each inducing row stands for ("distinct" rows: the exact
    #: model's duplicates, collapsed); None: one each (docs/lirl.md, 'The exact model,
    #: collapsed').
    inducing_multiplicity: np.ndarray | None = None
    #: Each proficiency level's last soft value function (in memory, not saved): a warm refit's
    #: soft-Bellman solves start there instead of at zero.
    soft_values: dict[float, np.ndarray] | None = field(default=None, repr=False, compare=False)
    _cholesky: np.ndarray = field(init=False, repr=False)
    _alpha: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.inducing_multiplicity = checked_multiplicity(
            self.inducing_multiplicity, len(self.inducing_states))
        self._cholesky, _ = linalg.robust_cholesky(self.kernel_uu())
        self._alpha = sla.cho_solve((self._cholesky, True), self.u)

    @property
    def kernel(self) -> LeveragedKernel:
        """The leveraged kernel at the fitted hyperparameters."""
        return LeveragedKernel(SquaredExponentialARD.from_theta(
            self.theta, self.position_noise, self.inducing_features.shape[1]))

    @property
    def alpha(self) -> np.ndarray:
        """K_uu^-1 u: the weights of the inducing columns in every prediction."""
        return self._alpha

    def kernel_uu(self) -> np.ndarray:
        """K_uu at the fitted hyperparameters, the collapsed duplicates' diagonal included."""
        k_uu = self.kernel(self.inducing_features, self.inducing_leverage)
        if self.inducing_multiplicity is not None:
            base = self.kernel.base
            k_uu[np.diag_indices_from(k_uu)] -= duplicate_diagonal(base, self.inducing_multiplicity)
        return k_uu

    def _cross(self, features: np.ndarray, proficiency: float) -> np.ndarray:
        features = np.asarray(features, dtype=np.float64)
        leverage = np.full(len(features), float(proficiency))
        return self.kernel(features, leverage, self.inducing_features, self.inducing_leverage)

    def predict(self, features: np.ndarray, proficiency: float = 1.0) -> np.ndarray:
        """Reward of a proficiency-l demonstrator (the expert's by default) at any features."""
        return self._by_rows(features, lambda x: self._cross(x, proficiency) @ self._alpha)

    def variance(self, features: np.ndarray, proficiency: float = 1.0) -> np.ndarray:
        """GP predictive variance k(x, x) - k_xu K_uu^-1 k_ux per row of features."""

        def rows(x: np.ndarray) -> np.ndarray:
            half = sla.solve_triangular(self._cholesky, self._cross(x, proficiency).T, lower=True)
            prior = self.beta + (self.kernel.base.bias or 0.0)  # k(x, x)
            return np.maximum(prior - (half**2).sum(axis=0), 0.0)

        return self._by_rows(features, rows)

    def _by_rows(
        self, features: np.ndarray, function: Callable[[np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """function(features), on distinct rows in blocks where a features x m array is large."""
        features = np.asarray(features, dtype=np.float64)
        m = len(self.inducing_states)
        if linalg.fits_dense(len(features), m):
            return function(features)
        distinct, _, group = unique_rows(features)
        values = np.concatenate(
            [function(distinct[block]) for block in linalg.row_blocks(len(distinct), m)]
        )
        return values[group.ravel()]

    @property
    def beta(self) -> float:
        return float(np.exp(self.theta[0]))

    @property
    def lambdas(self) -> np.ndarray:
        return np.exp(self.theta[1:])


def same_reward_outputs(
    model: LIRLModel,
    inducing: np.ndarray,
    features: np.ndarray,
    multiplicity: np.ndarray | None = None,
) -> np.ndarray | None:
    """Outputs at `inducing` (sorted states, holding all of model's, at its leverage, with
    these multiplicities) whose reward is model's exactly, u = K_nn[:, old] K_oo^-1 u_old;
    None if they do not hold it."""
    old, leverage = model.inducing_states, model.inducing_leverage
    positions = np.searchsorted(inducing, old)
    if np.any(positions >= len(inducing)) or not np.array_equal(inducing[positions], old):
        return None
    if not np.all(leverage == leverage[0]):
        return None
    grown = LIRLModel(inducing, features[inducing], np.full(len(inducing), leverage[0]),
                      np.zeros(len(inducing)), model.theta, model.position_noise,
                      inducing_multiplicity=multiplicity)
    return grown.kernel_uu()[:, positions] @ model.alpha
