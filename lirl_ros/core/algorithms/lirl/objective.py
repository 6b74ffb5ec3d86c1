"""LIRL's objective (6) and its analytic gradient, evaluated for L-BFGS.

params = (u, theta, proficiency params): the inducing outputs, the kernel's log
hyperparameters (its ``hyperparameters`` give their bounds) and whatever the proficiency
strategy adds (none for the paper's fixed labels; one reward scale per group when estimated,
core.algorithms.lirl.proficiency). The strategy says how each group's reward follows the
inducing outputs (its leverage correlation D, groups x m: r_g = K_ru diag(D_g) alpha), which
groups share a soft-Bellman solve, its prior, and its gradient from the likelihood's pieces
h = K_ru^T G (m x groups, G the likelihood's gradient in each group's reward) and alpha =
K_uu^-1 u: dJ/dD_gj = h_jg alpha_j.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from lirl_ros.core.algorithms.kernels import (
    POSITION_NOISE,
    SquaredExponentialARD,
    fold_matrix,
    leverage_correlation,
)
from lirl_ros.core.algorithms.lirl import linalg
from lirl_ros.core.algorithms.lirl.inducing import (
    checked_multiplicity,
    duplicate_diagonal,
    unique_rows,
)
from lirl_ros.core.algorithms.results import REFUSED_VALUE
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for, uses_goal_model
from lirl_ros.core.engine.likelihood import pseudo_start, soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP, SoftSolution, WarmSoftSolver
from lirl_ros.core.engine.split import SplitTerms, split_for

__all__ = [
    "Bound",
    "FixedLabels",
    "LIRLObjective",
    "LooseRun",
    "Minimised",
    "ProficiencyStrategy",
    "nonempty_groups",
]

#: (low, high) of one parameter; None: unbounded.
Bound = tuple[float | None, float | None]
#: What L-BFGS minimises: params -> (negated objective, its gradient).
Minimised = Callable[[np.ndarray], tuple[float, np.ndarray]]
#: A loose L-BFGS run: (function, x0, bounds) -> scipy's OptimizeResult.
LooseRun = Callable[[Minimised, np.ndarray, list[Bound]], Any]
#: Up to this many rows x inducing entries (128 MiB) the blocked objective keeps its kernel
#: blocks for the gradient pass instead of forming them again. Read at call time.
_KEPT_ENTRIES = 1 << 24


class ProficiencyStrategy(Protocol):
    """What the objective needs of the groups' proficiencies: the parameters it adds after
    (u, theta), their bounds and start, each group's correlation with the inducing outputs at
    those parameters, which groups may share a soft-Bellman solve, its prior and its gradient."""

    @property
    def n_params(self) -> int: ...

    def bounds(self) -> list[Bound]: ...

    def start(self) -> np.ndarray: ...

    def correlation(self, params: np.ndarray, inducing_leverage: np.ndarray) -> np.ndarray:
        """D (groups x m) at the strategy's params."""
        ...

    def shared_solves(self, params: np.ndarray) -> list[float] | None:
        """A key per group, equal keys for equal rewards (one solve serves them); None: one
        solve each."""
        ...

    def prior(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        """Its prior term and that term's gradient in its params."""
        ...

    def likelihood_gradient(
        self, params: np.ndarray, leverage_terms: np.ndarray, alpha: np.ndarray
    ) -> np.ndarray:
        """The likelihood's gradient in its params from h (m x groups) and alpha."""
        ...


def nonempty_groups(counts: DemonstrationCounts) -> np.ndarray:
    """Which proficiency groups hold a demonstration: the groups the objective fits."""
    return counts.n_demonstrations > 0


class FixedLabels:
    """The paper: each group's proficiency is its label, the objective's default. No
    parameters, no prior; a warm refit reuses each level's soft values; nothing to refine."""

    n_params = 0
    keeps_soft_values = True
    #: The fit may move the objective onto more pivoted rows after the restarts.
    repivots = True

    def __init__(self, levels: np.ndarray) -> None:
        self.levels = np.asarray(levels, dtype=np.float64)

    @classmethod
    def of(cls, counts: DemonstrationCounts) -> FixedLabels:
        """The labels of the groups the objective fits."""
        return cls(counts.proficiencies[nonempty_groups(counts)])

    def bounds(self) -> list[Bound]:
        return []

    def start(self) -> np.ndarray:
        return np.empty(0)

    def correlation(self, params: np.ndarray, inducing_leverage: np.ndarray) -> np.ndarray:
        return leverage_correlation(self.levels, inducing_leverage)

    def shared_solves(self, params: np.ndarray) -> list[float] | None:
        return None

    def prior(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        return 0.0, np.empty(0)

    def likelihood_gradient(
        self, params: np.ndarray, leverage_terms: np.ndarray, alpha: np.ndarray
    ) -> np.ndarray:
        return np.empty(0)

    def refine(
        self,
        objective: LIRLObjective,
        run: LooseRun,
        params: np.ndarray,
        value: float,
        screen_iterations: int,
    ) -> tuple[np.ndarray, int]:
        """Nothing after the restarts: (params, 0 iterations)."""
        return params, 0

    def finish(
        self, objective: LIRLObjective, params: np.ndarray, value: float
    ) -> tuple[np.ndarray, float, dict[str, object]]:
        """The fitted params as they are, and no result info of its own."""
        return params, value, {}


@dataclass
class _Terms:
    """One evaluation's value, parts and gradients before the strategy's share."""

    value: float
    parts: dict[str, float]
    grad_u: np.ndarray
    grad_theta: np.ndarray
    leverage_terms: np.ndarray  # h = K_ru^T G, m x groups
    alpha: np.ndarray


class LIRLObjective:
    """Negative objective (6) and its gradient in params; minimised by L-BFGS.

    Keeps each group's last soft value function to warm-start the next solve.
    """

    def __init__(
        self,
        mdp: MDP,
        features: np.ndarray,
        counts: DemonstrationCounts,
        inducing_states: np.ndarray,
        inducing_leverage: np.ndarray | float = 1.0,
        solver_tol: float = 1e-6,
        position_noise: float = POSITION_NOISE,
        inducing_multiplicity: np.ndarray | None = None,
        proficiency: ProficiencyStrategy | None = None,
        demonstrator: DemonstratorOptions | None = None,
        learned_level: bool = False,
    ) -> None:
        self.mdp = mdp
        #: Whether the kernel has a constant part (InducingOptions.reward_level).
        self.learned_level = bool(learned_level)
        self.features = np.asarray(features, dtype=np.float64)
        self.inducing_states = np.asarray(inducing_states, dtype=np.int64)
        # States sharing a feature vector share every kernel row: work on the distinct rows.
        self.distinct_features, _, self.feature_group = unique_rows(self.features)
        n_states = len(self.features)
        self._group_sum = sp.csr_matrix(
            (np.ones(n_states), (self.feature_group, np.arange(n_states))),
            shape=(len(self.distinct_features), n_states),
        )
        m = len(self.inducing_states)
        self.inducing_leverage = np.broadcast_to(
            np.asarray(inducing_leverage, dtype=np.float64), (m,)
        ).copy()
        # Inducing states sharing a feature vector share kernel columns: the kernel is computed
        # against the distinct inducing rows (inducing_distinct) and expanded (inducing_column);
        # K_uu is K_ru at the inducing rows with its diagonal set.
        self.inducing_rows = self.feature_group[self.inducing_states]
        self.inducing_distinct, columns = np.unique(self.inducing_rows, return_inverse=True)
        self.inducing_column = columns.ravel()
        self._inducing_fold = fold_matrix(self.inducing_column, len(self.inducing_distinct))
        keep = nonempty_groups(counts)
        self.proficiencies = counts.proficiencies[keep]
        self.state_action = counts.state_action[keep]
        # The pseudo initial distribution of each group depends on its counts only.
        self._pseudo_starts = [pseudo_start(mdp, counts) for counts in self.state_action]
        self.proficiency = proficiency if proficiency is not None else FixedLabels.of(counts)
        self.uu_correlation = leverage_correlation(self.inducing_leverage, self.inducing_leverage)
        self.position_noise = position_noise
        #: The kernel params start at; its hyperparameters give theta's bounds.
        self.initial_kernel = SquaredExponentialARD.initial(self.features.shape[1], position_noise,
                                                            bias=learned_level)
        self._n_theta = len(self.initial_kernel.bounds())
        # The exact model's duplicated inducing states, collapsed onto their rows: n_i states
        # per inducing row (None: one each, the plain objective).
        self.multiplicity = checked_multiplicity(inducing_multiplicity, m)
        self.solvers = [WarmSoftSolver(mdp, solver_tol) for _ in self.proficiencies]
        #: The demonstrator model's options; goals: the goal-conditioned likelihood where they
        #: choose it (core.engine.goals), None for the paper's.
        self.demonstrator = demonstrator if demonstrator is not None else DemonstratorOptions()
        #: blocks: the likelihood block by block where a split of this MDP is active (a union's
        #: worlds, core.engine.split); the solvers above then only hold each group's soft values.
        self.blocks: SplitTerms | None = None
        split = split_for(mdp)
        if split is None:
            self.goals = goal_likelihood_for(mdp, counts, self.demonstrator, keep)
        else:
            goal = uses_goal_model(counts, self.demonstrator)
            routes = [r for r, k in zip(counts.routes, keep) if k] if goal else None
            self.blocks = split.terms(self.state_action, routes, self.demonstrator.goal_discount)
            self.goals = self.blocks if goal else None  # its `unreachable`, for the fit's info
        self.evaluations = 0

    @property
    def n_inducing(self) -> int:
        return len(self.inducing_states)

    @property
    def n_base(self) -> int:
        """Where the proficiency params begin: after u and theta."""
        return self.n_inducing + self._n_theta

    def set_solver_tol(self, tol: float) -> None:
        """Soft-Bellman residual for later evaluations (loose runs need less than a final one)."""
        for solver in self.solvers:
            solver.tol = tol

    def split(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(u, theta) of params."""
        return params[: self.n_inducing], params[self.n_inducing : self.n_base]

    def proficiency_params(self, params: np.ndarray) -> np.ndarray:
        """The proficiency strategy's share of params."""
        return np.asarray(params[self.n_base :], dtype=np.float64)

    def bounds(self) -> list[Bound]:
        """Free outputs, the kernel's hyperparameter bounds, the strategy's bounds."""
        free: list[Bound] = [(None, None)] * self.n_inducing
        return free + self.initial_kernel.bounds() + self.proficiency.bounds()

    def initial_params(self, u: np.ndarray) -> np.ndarray:
        """u with the initial kernel and the strategy's start."""
        return np.concatenate([u, self.initial_kernel.theta, self.proficiency.start()])

    def evaluate(self, params: np.ndarray) -> tuple[float, np.ndarray, dict[str, float]]:
        """(objective (6), its gradient, the parts) at params; maximise this."""
        self.evaluations += 1
        u, theta = self.split(params)
        own = self.proficiency_params(params)
        correlation = self.proficiency.correlation(own, self.inducing_leverage)
        shared = self.proficiency.shared_solves(own)
        kernel = SquaredExponentialARD.from_theta(theta, self.position_noise,
                                                  self.features.shape[1])
        if linalg.fits_dense(len(self.distinct_features), len(self.inducing_distinct)):
            terms = self._dense_terms(u, kernel, correlation, shared)
        else:
            terms = self._blocked_terms(u, theta, kernel, correlation, shared)
        prior, prior_gradient = self.proficiency.prior(own)
        own_gradient = self.proficiency.likelihood_gradient(own, terms.leverage_terms, terms.alpha)
        terms.parts["proficiency_prior"] = prior
        gradient = np.concatenate([terms.grad_u, terms.grad_theta, own_gradient + prior_gradient])
        return terms.value + prior, gradient, terms.parts

    def _dense_terms(
        self,
        u: np.ndarray,
        kernel: SquaredExponentialARD,
        correlation: np.ndarray,
        shared: list[float] | None,
    ) -> _Terms:
        """The terms with one distinct rows x distinct inducing kernel array."""
        distinct_inducing = self.distinct_features[self.inducing_distinct]
        base_rd = kernel(self.distinct_features, distinct_inducing)  # distinct rows and columns
        base_ru = base_rd[:, self.inducing_column]
        chol, k_inv, k_inv_cubed, alpha = self._inducing_terms(
            base_ru[self.inducing_rows], kernel, u)
        scaled_alpha = correlation * alpha

        # IRL likelihood of every proficiency group, r_i = K_ru diag(d_i) alpha.
        rewards = (base_ru @ scaled_alpha.T)[self.feature_group]  # (S, groups)
        likelihood, distinct_gradients = self._likelihood(rewards, shared)
        leverage_terms = base_ru.T @ distinct_gradients  # (m, groups): d J / d group scale
        d_alpha = (leverage_terms * correlation.T).sum(axis=1)
        grad_ru = distinct_gradients @ scaled_alpha  # dJ/d base K over distinct rows

        gp, prior, grad_u, grad_uu, grad_duplicates = self._gp_terms(
            u, kernel, chol, k_inv, k_inv_cubed, alpha, d_alpha)
        grad_theta = kernel.contract_gradient_nested(
            grad_ru,
            grad_uu,
            base_rd,
            self.distinct_features,
            distinct_inducing,
            self.inducing_distinct,
            self._inducing_fold,
        )
        grad_theta += grad_duplicates
        parts = {"likelihood": likelihood, "gp": gp, "prior": prior}
        return _Terms(likelihood + gp + prior, parts, grad_u, grad_theta, leverage_terms, alpha)

    def _blocked_terms(
        self,
        u: np.ndarray,
        theta: np.ndarray,
        kernel: SquaredExponentialARD,
        correlation: np.ndarray,
        shared: list[float] | None,
    ) -> _Terms:
        """The terms without one distinct rows x inducing array: the kernel in row blocks,
        kept for the gradient pass up to _KEPT_ENTRIES, else formed again (docs/lirl.md,
        'Memory and the blocked objective')."""
        x = self.distinct_features
        y = x[self.inducing_distinct]
        fold, columns = self._inducing_fold, self.inducing_column
        base_yy = kernel(y, y)  # all entries noised, as K_ru's rows at the inducing rows
        chol, k_inv, k_inv_cubed, alpha = self._inducing_terms(
            base_yy[np.ix_(columns, columns)], kernel, u)
        folded_alpha = np.asarray(fold @ (correlation * alpha).T)  # (distinct inducing, groups)
        blocks = linalg.row_blocks(len(x), len(y))
        kept = [kernel(x[b], y) for b in blocks] if len(x) * len(y) <= _KEPT_ENTRIES else None
        distinct_rewards = np.concatenate([
            (kernel(x[b], y) if kept is None else kept[i]) @ folded_alpha
            for i, b in enumerate(blocks)
        ])
        likelihood, gradients = self._likelihood(distinct_rewards[self.feature_group], shared)

        grad_theta = np.zeros(len(theta))
        k_t_g = np.zeros((len(y), gradients.shape[1]))
        for i, b in enumerate(blocks):  # sum over rows of C * dK_ru, C = G alpha^T folded onto y
            base = kernel(x[b], y) if kept is None else kept[i]
            k_t_g += base.T @ gradients[b]
            grad_theta += kernel.contract_gradient(gradients[b] @ folded_alpha.T, base, x[b], y)
        leverage_terms = k_t_g[columns]
        d_alpha = (leverage_terms * correlation.T).sum(axis=1)

        gp, prior, grad_u, grad_uu, grad_duplicates = self._gp_terms(
            u, kernel, chol, k_inv, k_inv_cubed, alpha, d_alpha)
        grad_theta += kernel.contract_gradient_inducing(grad_uu, base_yy, y, fold)
        grad_theta += grad_duplicates
        parts = {"likelihood": likelihood, "gp": gp, "prior": prior}
        return _Terms(likelihood + gp + prior, parts, grad_u, grad_theta, leverage_terms, alpha)

    def _gp_terms(
        self,
        u: np.ndarray,
        kernel: SquaredExponentialARD,
        chol: np.ndarray,
        k_inv: np.ndarray,
        k_inv_cubed: np.ndarray,
        alpha: np.ndarray,
        d_alpha: np.ndarray,
    ) -> tuple[float, float, np.ndarray, np.ndarray, np.ndarray]:
        """The GP and prior terms of objective (6), the gradient in u, the weights of dK_uu
        (correlation included) and the rest of the theta gradient (hyperprior, duplicates).

        With multiplicities n (W = diag 1/n), the terms are the exact model's with its n_i
        duplicates of each row: log|K| and tr(K^-2) gain sum log n + E log s and E / s^2
        (E = sum n - m duplicates, s = beta (1 - c)), and tr(K^-2) is tr(K^-1 W K^-1 W)
        (docs/lirl.md, 'The exact model, collapsed')."""
        m = self.n_inducing
        log_det = 2.0 * np.log(np.diag(chol)).sum()
        gp = -0.5 * u @ alpha - 0.5 * log_det - 0.5 * m * np.log(2.0 * np.pi)
        lambdas = kernel.lambdas
        grad_theta = np.zeros(self._n_theta)
        width = len(lambdas)
        if self.multiplicity is None:
            prior = -0.5 * float(np.sum(k_inv * k_inv))  # tr(K^-2) = ||K^-1||_F^2
        else:
            weight = 1.0 / self.multiplicity
            weighted = k_inv * weight
            prior = -0.5 * float(np.sum(weighted * weighted.T))
            k_inv_cubed = weighted @ weighted @ k_inv  # K^-1 W K^-1 W K^-1
            extra_gp, extra_prior, grad_theta = self._duplicate_terms(kernel)
            gp += extra_gp
            prior += extra_prior
        prior -= float(np.log(lambdas + 1.0).sum())
        b = k_inv @ d_alpha
        grad_u = b - alpha
        grad_uu = -np.outer(b, alpha) + 0.5 * np.outer(alpha, alpha) - 0.5 * k_inv + k_inv_cubed
        grad_uu *= self.uu_correlation  # K_uu = correlation * base: chain rule
        if self.multiplicity is not None:  # the diagonal's share, -beta (1 - c)(1 - 1/n)
            lost = float(np.diag(grad_uu) @ (1.0 - 1.0 / self.multiplicity))
            c = kernel.noise_factor()
            grad_theta[0] -= kernel.beta * (1.0 - c) * lost
            grad_theta[1:1 + width] -= (0.5 * kernel.position_noise * lambdas * c * kernel.beta
                                        * lost)
        grad_theta[1:1 + width] -= lambdas / (lambdas + 1.0)
        return float(gp), prior, grad_u, grad_uu, grad_theta

    def _duplicate_terms(self, kernel: SquaredExponentialARD) -> tuple[float, float, np.ndarray]:
        """-1/2 (sum log n + E log s + E log 2 pi) and -1/2 E / s^2, and their theta gradient."""
        duplicates = float(self.multiplicity.sum() - self.n_inducing)
        c = kernel.noise_factor()
        s = kernel.beta * (1.0 - c)
        log_s = np.log(s)
        gp = -0.5 * (np.log(self.multiplicity).sum() + duplicates * (log_s + np.log(2 * np.pi)))
        prior = -0.5 * duplicates / s**2
        # d log s / d log beta = 1; d log s / d log lambda_k = (position_noise / 2) lambda_k c/(1-c)
        d_log_s = np.concatenate(
            [[1.0], 0.5 * kernel.position_noise * kernel.lambdas * c / (1.0 - c),
             [0.0] * (self._n_theta - 1 - len(kernel.lambdas))]  # the constant part: none
        )
        return float(gp), float(prior), (-0.5 * duplicates + duplicates / s**2) * d_log_s

    def _inducing_terms(
        self, base_uu: np.ndarray, kernel: SquaredExponentialARD, u: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What both evaluation paths need of K_uu: its Cholesky factor, K^-1, K^-3 and
        alpha = K^-1 u."""
        np.fill_diagonal(base_uu, kernel.beta + (kernel.bias or 0.0))
        if self.multiplicity is not None:
            base_uu[np.diag_indices_from(base_uu)] -= duplicate_diagonal(kernel, self.multiplicity)
        chol, _ = linalg.robust_cholesky(self.uu_correlation * base_uu)
        if self.multiplicity is None:
            k_inv, k_inv_cubed = linalg.inverse_powers(chol)
        else:  # _gp_terms forms the weighted power
            k_inv = k_inv_cubed = linalg.cholesky_inverse(chol)
        alpha = k_inv @ u
        return chol, k_inv, k_inv_cubed, alpha

    def _likelihood(
        self, rewards: np.ndarray, shared: list[float] | None
    ) -> tuple[float, np.ndarray]:
        """Sum of the groups' soft-Bellman log likelihoods, and d/d reward on distinct rows.

        Groups with equal keys in `shared` have equal reward columns: the first one's soft
        solve serves the others (each adopts its solver's state and solves its own occupancy).
        Goal-conditioned, each group's path likelihood instead; split (core.engine.split),
        the blocks' terms summed.
        """
        if self.blocks is not None:
            likelihood, reward_gradients = self.blocks(rewards, shared, self.solvers)
            return likelihood, self._group_sum @ reward_gradients
        likelihood = 0.0
        reward_gradients = np.empty_like(rewards)
        if self.goals is not None:
            for i in range(len(self.proficiencies)):
                value, reward_gradients[:, i] = self.goals(i, rewards[:, i])
                likelihood += value
            return likelihood, self._group_sum @ reward_gradients
        solved: dict[float, tuple[int, SoftSolution]] = {}  # key -> (group solved, its solution)
        for i in range(len(self.proficiencies)):
            key = i if shared is None else shared[i]
            first = solved.get(key)
            if first is not None:
                self.solvers[i].adopt(self.solvers[first[0]])
            lik = soft_log_likelihood(
                self.mdp,
                rewards[:, i],
                self.state_action[i],
                solver=self.solvers[i],
                start=self._pseudo_starts[i],
                solution=None if first is None else first[1],
            )
            if first is None:
                solved[key] = (i, lik.solution)
            likelihood += lik.value
            reward_gradients[:, i] = lik.gradient
        return likelihood, self._group_sum @ reward_gradients

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        """Negated for minimisation; non-finite values become a large finite penalty."""
        try:
            value, gradient, _ = self.evaluate(params)
        except (np.linalg.LinAlgError, FloatingPointError):
            return REFUSED_VALUE, np.zeros_like(params)
        if not np.isfinite(value) or not np.all(np.isfinite(gradient)):
            return REFUSED_VALUE, np.zeros_like(params)
        return -value, -gradient
