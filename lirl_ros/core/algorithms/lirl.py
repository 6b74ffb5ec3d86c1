"""LIRL: inverse reinforcement learning with leveraged Gaussian processes (Lee, Choi, Oh).

The reward of a demonstrator with proficiency l is r_l = K_F(l),u K_uu^-1 u, where u are reward
values at inducing states carrying a leverage (the expert's +1 by default) and K is the
leveraged SE-ARD kernel. LIRL maximises objective (6) of the paper over u, beta and lambda:

    sum_groups log P(counts_i | r_i)                          (soft-Bellman IRL likelihood)
    - 1/2 u^T K_uu^-1 u - 1/2 log|K_uu| - m/2 log 2 pi        (GP marginal likelihood of u)
    - 1/2 tr(K_uu^-2) - sum_k log(lambda_k + 1)               (hyperparameter priors)

with analytic gradients and L-BFGS, restarts as Levine's toolkit does them. Demonstrations enter
only as per-proficiency (state, action) counts: one soft-Bellman solve and one sparse occupancy
solve per proficiency group per evaluation, whatever the number of demonstrations.

GPIRL (Levine et al. 2011) is exactly this objective given only the proficiency-1 groups
(``fit_gpirl``): with inducing leverage +1, K_F(1),u = K_ru and the leveraged kernel reduces to
SE-ARD.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import minimize

from lirl_ros.core.algorithms.kernels import (
    POSITION_NOISE,
    LeveragedKernel,
    SquaredExponentialARD,
    fold_matrix,
    leverage_correlation,
)
from lirl_ros.core.algorithms.options import choice, flag, number, whole
from lirl_ros.core.algorithms.results import FitResult, IRLProblem, irl_algorithm
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.likelihood import pseudo_start, soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP, SoftSolution, WarmSoftSolver

__all__ = [
    "LIRLModel",
    "LIRLObjective",
    "fit",
    "fit_gpirl",
    "inverse_powers",
    "robust_cholesky",
    "distinct_rows_of",
    "unique_rows",
    "visited_multiplicity",
    "select_inducing_states",
    "pivoted_inducing_states",
    "pivoted_cholesky",
]

DEFAULT_INDUCING = 64
INITIAL_BETA = 5.0
INITIAL_LAMBDA = 1.0
#: Bounds on log hyperparameters: far outside anything a fit reaches, they only stop overflow.
LOG_BETA_BOUNDS = (-12.0, 12.0)
LOG_LAMBDA_BOUNDS = (-15.0, 8.0)
RestartScheme = Literal["toolkit", "single"]
InducingRows = Literal["auto", "states", "distinct", "pivoted"]
#: inducing_rows "auto" puts inducing points on distinct feature rows once more than this many
#: states are visited; at most this many it keeps the toolkit's every-visited-state set, so no
#: 32x32 fit changes (docs/lirl.md, 'Inducing rows').
DISTINCT_ROWS_FROM = 1024
#: inducing_rows "auto" (past DISTINCT_ROWS_FROM) selects inducing rows by pivoted Cholesky once
#: more distinct rows than this are visited, and "pivoted" never takes more (docs/lirl.md,
#: 'Pivoted inducing rows').
INDUCING_BUDGET = 512
#: Pivoted Cholesky stops once no visited row keeps more than this fraction of its prior
#: variance unexplained by the inducing rows (docs/lirl.md, 'Pivoted inducing rows').
PIVOT_TOLERANCE = 1e-3


def robust_cholesky(matrix: np.ndarray, max_tries: int = 12) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor, adding jitter (1e-10 x mean diagonal, x10 per try) if needed."""
    scale = max(float(np.mean(np.diag(matrix))), 1e-300)
    for jitter in [0.0] + [1e-10 * scale * 10.0**i for i in range(max_tries)]:
        shifted = matrix + jitter * np.eye(len(matrix)) if jitter else matrix
        factor, info = sla.lapack.dpotrf(shifted, lower=1, clean=1)
        if info == 0:
            return factor, jitter
    raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")


#: From this many inducing points on, inverse_powers forms K^-3 by trmm + syrk instead of two
#: matrix products (docs/lirl.md, 'GP algebra').
_TRIANGULAR_POWERS_FROM = 512


def _symmetric(half: np.ndarray, lower: bool) -> np.ndarray:
    """The full symmetric matrix from one triangle (the other is ignored)."""
    triangle = np.tril(half) if lower else np.triu(half)
    return triangle + (np.tril(triangle, -1) if lower else np.triu(triangle, 1)).T


def inverse_powers(chol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K^-1 and K^-3 from K's lower Cholesky factor L (the GP term and the tr(K^-2) prior).

    Small m: K^-1 by LAPACK potri, K^-3 as two products. Large m: M = L^-1, K^-1 = M^T M, and
    K^-3 = B B^T with B = K^-1 M^T (a triangular product and a symmetric rank-m update).
    """
    if len(chol) < _TRIANGULAR_POWERS_FROM:
        inverse, info = sla.lapack.dpotri(chol, lower=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"potri failed (info {info})")
        inverse = _symmetric(inverse, lower=True)
        return inverse, (inverse @ inverse) @ inverse
    factor_inverse, info = sla.lapack.dtrtri(chol, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"trtri failed (info {info})")
    inverse, info = sla.lapack.dlauum(factor_inverse, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"lauum failed (info {info})")
    inverse = _symmetric(inverse, lower=True)
    half = sla.blas.dtrmm(1.0, factor_inverse, inverse, side=1, lower=1, trans_a=1)
    return inverse, _symmetric(sla.blas.dsyrk(1.0, half), lower=False)


def select_inducing_states(
    counts: DemonstrationCounts,
    features: np.ndarray,
    rng: np.random.Generator,
    target: int = DEFAULT_INDUCING,
    max_inducing: int | None = None,
    random_inducing: int = 0,
    distinct: bool = False,
) -> np.ndarray:
    """The toolkit's inducing set: every visited state, plus random unvisited ones up to `target`.

    With max_inducing, a larger visited set is cut to that many: distinct feature vectors first
    (a duplicate input adds almost nothing to the GP), most visited first. random_inducing
    adds at least that many random unvisited states however many are visited (the toolkit
    adds none once the visited states reach `target`). With distinct, no two inducing states
    share a feature row: the most visited state stands for each visited row, and random ones
    come from rows not yet represented (docs/lirl.md, 'Inducing rows').
    """
    n_states = len(features)
    visits = counts.state_action.sum(axis=(0, 2)) if counts.total else np.zeros(n_states)
    visited = np.flatnonzero(visits > 0)
    if distinct:
        return _distinct_inducing(visited, visits, features, rng, target, random_inducing)
    if max_inducing is not None and len(visited) > max_inducing:
        by_visits = visited[np.argsort(-visits[visited], kind="stable")]
        _, first, _ = unique_rows(features[by_visits])
        distinct_states = by_visits[np.sort(first)]
        rest = np.setdiff1d(by_visits, distinct_states, assume_unique=True)
        rest = rest[np.argsort(-visits[rest], kind="stable")]
        visited = np.sort(np.concatenate([distinct_states, rest])[:max_inducing])
    target = max(target, len(visited) + random_inducing)
    if len(visited) >= min(target, n_states):
        return visited
    unvisited = np.setdiff1d(np.arange(n_states), visited)
    extra = rng.choice(unvisited, size=min(target, n_states) - len(visited), replace=False)
    return np.sort(np.concatenate([visited, extra]))


def unique_rows(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """np.unique(values, axis=0, return_index=True, return_inverse=True), exactly, and fast:
    numpy sorts rows as structured records, a lexsort over the columns is far quicker
    (docs/lirl.md, 'Fast distinct rows')."""
    values = np.asarray(values)
    if values.ndim != 2 or len(values) == 0 or values.shape[1] == 0:
        distinct, first, inverse = np.unique(
            values, axis=0, return_index=True, return_inverse=True
        )
        return distinct, first, inverse.ravel()
    order = np.lexsort(values.T[::-1])  # stable: each group's first is its earliest row
    ordered = values[order]
    starts = np.empty(len(values), dtype=bool)
    starts[0] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=starts[1:])
    inverse = np.empty(len(values), dtype=np.int64)
    inverse[order] = np.cumsum(starts) - 1
    return ordered[starts], order[starts], inverse


def _first_per_row(states: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The first state of `states` (in their order) for each distinct value of rows[states]."""
    _, first = np.unique(rows[states], return_index=True)
    return states[np.sort(first)]


def _distinct_inducing(
    visited: np.ndarray,
    visits: np.ndarray,
    features: np.ndarray,
    rng: np.random.Generator,
    target: int,
    random_inducing: int,
) -> np.ndarray:
    """One inducing state per distinct visited feature row, plus random unrepresented rows."""
    rows = unique_rows(features)[2]
    by_visits = visited[np.argsort(-visits[visited], kind="stable")]
    chosen = _first_per_row(by_visits, rows)
    wanted = min(max(target, len(chosen) + random_inducing), len(features)) - len(chosen)
    taken = np.zeros(rows.max() + 1, dtype=bool)
    taken[rows[chosen]] = True
    # Draw as the toolkit does (so with no repeated rows the set is the toolkit's, exactly),
    # drop draws of rows already taken, and draw again for the shortfall.
    while wanted > 0:
        candidates = np.flatnonzero(~taken[rows])
        if len(candidates) == 0:
            break
        draws = rng.choice(candidates, size=min(wanted, len(candidates)), replace=False)
        fresh = _first_per_row(draws, rows)
        taken[rows[fresh]] = True
        chosen = np.concatenate([chosen, fresh])
        wanted -= len(fresh)
    return np.sort(chosen)


#: A residual prior variance at most this fraction of beta is rounding: the row is explained.
_EXPLAINED = 1e-12


def pivoted_cholesky(
    rows: np.ndarray,
    kernel: SquaredExponentialARD,
    budget: int,
    tolerance: float = PIVOT_TOLERANCE,
    forced: int = 0,
) -> np.ndarray:
    """Greedy pivoted Cholesky of kernel(rows, rows): indices of the rows picked, in order.

    The first `forced` rows are taken as they are; then, while fewer than `budget` are taken,
    the row with the largest residual variance k(x, x) - k_xP K_PP^-1 k_Px, until none has more
    than tolerance x beta. O(n budget^2) time, n x budget memory; ties go to the earlier row.
    """
    n = len(rows)
    limit = min(n, max(budget, forced))
    factor = np.zeros((limit, n))
    residual = np.full(n, kernel.beta)
    picked: list[int] = []
    for j in range(limit):
        pivot = j if j < forced else int(np.argmax(residual))
        if j >= max(forced, 1) and residual[pivot] <= tolerance * kernel.beta:  # one at least
            break
        picked.append(pivot)
        if residual[pivot] <= _EXPLAINED * kernel.beta:  # a forced row the others explain:
            residual[pivot] = 0.0  # kept, with nothing left to add to the factor
            continue
        column = kernel(rows, rows[pivot : pivot + 1])[:, 0] - factor[:j].T @ factor[:j, pivot]
        factor[j] = column / np.sqrt(residual[pivot])
        residual -= factor[j] ** 2
        residual[pivot] = 0.0
        np.maximum(residual, 0.0, out=residual)
    return np.asarray(picked, dtype=np.int64)


def pivoted_inducing_states(
    counts: DemonstrationCounts,
    features: np.ndarray,
    budget: int = INDUCING_BUDGET,
    tolerance: float = PIVOT_TOLERANCE,
    keep: np.ndarray | None = None,
    theta: np.ndarray | None = None,
) -> np.ndarray:
    """At most `budget` visited states on distinct, well-spread feature rows (sorted).

    Pivoted Cholesky of the SE-ARD kernel at log hyperparameters theta (None: the initial
    ones), without the position noise, over the distinct visited rows (each stood for by its
    most visited state, which breaks ties): the rows that explain the others' prior variance
    best. States in keep (a warm refit's old set, one per row) are taken first and always
    kept (docs/lirl.md, 'Pivoted inducing rows').
    """
    n_states, width = features.shape
    visits = counts.state_action.sum(axis=(0, 2)) if counts.total else np.zeros(n_states)
    visited = np.flatnonzero(visits > 0)
    rows = unique_rows(features)[2]
    candidates = _first_per_row(visited[np.argsort(-visits[visited], kind="stable")], rows)
    forced = 0
    if keep is not None and len(keep):
        keep = np.asarray(keep, dtype=np.int64)
        candidates = candidates[~np.isin(rows[candidates], rows[keep])]
        candidates = np.concatenate([keep, candidates])
        forced = len(keep)
    kernel = _pivoting_kernel(theta, width)
    picked = pivoted_cholesky(features[candidates], kernel, budget, tolerance, forced)
    return np.sort(candidates[picked])


def _pivoting_kernel(theta: np.ndarray | None, width: int) -> SquaredExponentialARD:
    """SE-ARD at log hyperparameters theta (None: the initial ones), without position noise:
    the kernel rows are pivoted and assigned in."""
    if theta is None:
        return SquaredExponentialARD(INITIAL_BETA, np.full(width, INITIAL_LAMBDA), 0.0)
    return SquaredExponentialARD.from_theta(theta, 0.0)


def checked_multiplicity(values: np.ndarray | None, m: int) -> np.ndarray | None:
    """Inducing multiplicities as float counts, None where all are 1; ValueError unless m
    finite numbers >= 1 (a model file's as much as a fit's)."""
    if values is None:
        return None
    multiplicity = np.asarray(values, dtype=np.float64)
    if multiplicity.shape != (m,) or not np.all(np.isfinite(multiplicity)) or np.any(
        multiplicity < 1
    ):
        raise ValueError(f"inducing_multiplicity must be {m} finite counts >= 1")
    return multiplicity if np.any(multiplicity > 1) else None


def visited_multiplicity(
    inducing: np.ndarray,
    counts: DemonstrationCounts,
    features: np.ndarray,
    theta: np.ndarray | None = None,
) -> np.ndarray:
    """How many of the exact model's inducing states (one per visited state) each inducing
    state stands for, at least 1: the visited states on its row, and those on visited rows
    left out (pivoted) whose row it correlates with most, under SE-ARD at log hyperparameters
    theta (None: the initial ones) without position noise (docs/lirl.md, 'The exact model,
    collapsed')."""
    inducing = np.asarray(inducing, dtype=np.int64)
    visited = np.flatnonzero(counts.state_action.sum(axis=(0, 2))) if counts.total else []
    rows = unique_rows(features)[2]
    per_row = np.bincount(rows[visited], minlength=rows.max() + 1)
    multiplicity = per_row[rows[inducing]].astype(np.float64)
    left_out = np.setdiff1d(np.unique(rows[visited]), rows[inducing])
    if len(left_out):
        stand_ins = _first_per_row(np.asarray(visited), rows)  # one visited state per row
        stand_ins = stand_ins[np.isin(rows[stand_ins], left_out)]
        kernel = _pivoting_kernel(theta, features.shape[1])
        block = max(1, _DENSE_ENTRIES // len(inducing))
        for i in range(0, len(stand_ins), block):
            part = stand_ins[i : i + block]
            nearest = np.argmax(kernel(features[part], features[inducing]), axis=1)
            multiplicity += np.bincount(nearest, weights=per_row[rows[part]],
                                        minlength=len(inducing))  # fmt: skip
    return np.maximum(multiplicity, 1.0)


def distinct_rows_of(states: np.ndarray, features: np.ndarray) -> np.ndarray:
    """`states` cut to the first of each feature row (a warm refit keeps its old states first)."""
    states = np.asarray(states, dtype=np.int64)
    rows = unique_rows(features[states])[2]
    return np.sort(states[_first_per_row(np.arange(len(states)), rows)])


#: Largest features x inducing array LIRLModel forms at once (32 MiB); larger inputs are taken
#: on distinct rows in blocks (docs/lirl.md, 'Memory and the blocked objective').
_DENSE_ENTRIES = 1 << 22
#: Up to this many rows x inducing entries (128 MiB) the blocked objective keeps its kernel
#: blocks for the gradient pass instead of forming them again.
_KEPT_ENTRIES = 1 << 24


def duplicate_diagonal(kernel: SquaredExponentialARD, multiplicity: np.ndarray) -> np.ndarray:
    """What K_uu's diagonal loses when each inducing row stands for n duplicated states:
    beta (1 - c) (1 - 1/n), c the position-noise factor (docs/lirl.md, 'The exact model,
    collapsed')."""
    return kernel.beta * (1.0 - kernel.noise_factor()) * (1.0 - 1.0 / multiplicity)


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
    #: model's duplicates, collapsed); None: one each (docs/lirl.md, 'The exact model, collapsed').
    inducing_multiplicity: np.ndarray | None = None
    #: Each proficiency level's last soft value function (in memory, not saved): a warm refit's
    #: soft-Bellman solves start there instead of at zero.
    soft_values: dict[float, np.ndarray] | None = field(default=None, repr=False, compare=False)
    _cholesky: np.ndarray = field(init=False, repr=False)
    _alpha: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.inducing_multiplicity = checked_multiplicity(
            self.inducing_multiplicity, len(self.inducing_states))
        k_uu = self._kernel_uu()
        self._cholesky, _ = robust_cholesky(k_uu)
        self._alpha = sla.cho_solve((self._cholesky, True), self.u)

    @property
    def kernel(self) -> LeveragedKernel:
        """The leveraged kernel at the fitted hyperparameters."""
        return LeveragedKernel(SquaredExponentialARD.from_theta(self.theta, self.position_noise))

    def _kernel_uu(self) -> np.ndarray:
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
            return np.maximum(self.beta - (half**2).sum(axis=0), 0.0)

        return self._by_rows(features, rows)

    def _by_rows(
        self, features: np.ndarray, function: Callable[[np.ndarray], np.ndarray]
    ) -> np.ndarray:
        """function(features), on distinct rows in blocks where a features x m array is large."""
        features = np.asarray(features, dtype=np.float64)
        m = len(self.inducing_states)
        if len(features) * m <= _DENSE_ENTRIES:
            return function(features)
        distinct, _, group = unique_rows(features)
        block = max(1, _DENSE_ENTRIES // m)
        values = np.concatenate(
            [function(distinct[i : i + block]) for i in range(0, len(distinct), block)]
        )
        return values[group.ravel()]

    @property
    def beta(self) -> float:
        return float(np.exp(self.theta[0]))

    @property
    def lambdas(self) -> np.ndarray:
        return np.exp(self.theta[1:])


class LIRLObjective:
    """Negative objective (6) and its gradient in (u, log beta, log lambda); minimised by L-BFGS.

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
    ) -> None:
        self.mdp = mdp
        self.features = np.asarray(features, dtype=np.float64)
        self.inducing_states = np.asarray(inducing_states, dtype=np.int64)
        # States sharing a feature vector share every kernel row: work on the distinct rows.
        self.distinct_features, _, self.feature_group = unique_rows(self.features)
        n_distinct = len(self.distinct_features)
        self._group_sum = sp.csr_matrix(
            (np.ones(len(self.features)), (self.feature_group, np.arange(len(self.features)))),
            shape=(n_distinct, len(self.features)),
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
        keep = counts.n_demonstrations > 0
        self.proficiencies = counts.proficiencies[keep]
        self.state_action = counts.state_action[keep]
        # The pseudo initial distribution of each group depends on its counts only.
        self._pseudo_starts = [pseudo_start(mdp, counts) for counts in self.state_action]
        # d_i: correlation of group i's reward with each inducing output.
        self.group_correlation = leverage_correlation(self.proficiencies, self.inducing_leverage)
        self.uu_correlation = leverage_correlation(self.inducing_leverage, self.inducing_leverage)
        self.position_noise = position_noise
        # The exact model's duplicated inducing states, collapsed onto their rows: n_i states
        # per inducing row (None: one each, the plain objective).
        self.multiplicity = checked_multiplicity(inducing_multiplicity, m)
        self.solvers = [WarmSoftSolver(mdp, solver_tol) for _ in self.proficiencies]
        self.evaluations = 0

    @property
    def n_inducing(self) -> int:
        return len(self.inducing_states)

    def set_solver_tol(self, tol: float) -> None:
        """Soft-Bellman residual for later evaluations (loose runs need less than a final one)."""
        for solver in self.solvers:
            solver.tol = tol

    def split(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return params[: self.n_inducing], params[self.n_inducing :]

    def bounds(self) -> list[tuple[float | None, float | None]]:
        n_lambda = self.features.shape[1]
        return [(None, None)] * self.n_inducing + [LOG_BETA_BOUNDS] + [LOG_LAMBDA_BOUNDS] * n_lambda

    def evaluate(self, params: np.ndarray) -> tuple[float, np.ndarray, dict[str, float]]:
        """(objective (6), its gradient, the parts) at params; maximise this."""
        self.evaluations += 1
        u, theta = self.split(params)
        kernel = SquaredExponentialARD.from_theta(theta, self.position_noise)
        if len(self.distinct_features) * len(self.inducing_distinct) > _DENSE_ENTRIES:
            return self._evaluate_blocked(u, theta, kernel)
        distinct_inducing = self.distinct_features[self.inducing_distinct]
        base_rd = kernel(self.distinct_features, distinct_inducing)  # distinct rows and columns
        base_ru = base_rd[:, self.inducing_column]
        chol, k_inv, k_inv_cubed, alpha, scaled_alpha = self._inducing_terms(
            base_ru[self.inducing_rows], kernel, u)

        # IRL likelihood of every proficiency group, r_i = K_ru diag(d_i) alpha.
        rewards = (base_ru @ scaled_alpha.T)[self.feature_group]  # (S, groups)
        likelihood, distinct_gradients = self._likelihood(rewards)  # (distinct rows, groups)
        leverage_terms = base_ru.T @ distinct_gradients  # (m, groups): d J / d group scale
        self._leverage_terms = (leverage_terms, alpha)  # for core.proficiency
        d_alpha = (leverage_terms * self.group_correlation.T).sum(axis=1)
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
        return likelihood + gp + prior, np.concatenate([grad_u, grad_theta]), parts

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
        grad_theta = np.zeros(1 + len(lambdas))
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
            grad_theta[1:] -= 0.5 * kernel.position_noise * lambdas * c * kernel.beta * lost
        grad_theta[1:] -= lambdas / (lambdas + 1.0)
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
            [[1.0], 0.5 * kernel.position_noise * kernel.lambdas * c / (1.0 - c)]
        )
        return float(gp), float(prior), (-0.5 * duplicates + duplicates / s**2) * d_log_s

    def _inducing_terms(
        self, base_uu: np.ndarray, kernel: SquaredExponentialARD, u: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """What both evaluation paths need of K_uu: its Cholesky factor, K^-1, K^-3, alpha =
        K^-1 u and alpha scaled by each group's leverage correlation ((groups, m))."""
        np.fill_diagonal(base_uu, kernel.beta)
        if self.multiplicity is not None:
            base_uu[np.diag_indices_from(base_uu)] -= duplicate_diagonal(kernel, self.multiplicity)
        chol, _ = robust_cholesky(self.uu_correlation * base_uu)
        if self.multiplicity is None:
            k_inv, k_inv_cubed = inverse_powers(chol)
        else:  # _gp_terms forms the weighted power
            inverse, info = sla.lapack.dpotri(chol, lower=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"potri failed (info {info})")
            k_inv = k_inv_cubed = _symmetric(inverse, lower=True)
        alpha = k_inv @ u
        return chol, k_inv, k_inv_cubed, alpha, self.group_correlation * alpha

    def _row_blocks(self) -> list[slice]:
        """Slices of the distinct rows, each at most _DENSE_ENTRIES kernel entries."""
        block = max(1, _DENSE_ENTRIES // len(self.inducing_distinct))
        return [slice(i, i + block) for i in range(0, len(self.distinct_features), block)]

    def _likelihood(
        self, rewards: np.ndarray, same: list[float] | None = None
    ) -> tuple[float, np.ndarray]:
        """Sum of the groups' soft-Bellman log likelihoods, and d/d reward on distinct rows.

        Groups with equal keys in `same` have equal reward columns: the first one's soft solve
        serves the others (each adopts its solver's state and solves its own occupancy).
        """
        likelihood = 0.0
        reward_gradients = np.empty_like(rewards)
        solved: dict[float, tuple[int, SoftSolution]] = {}  # key -> (group solved, its solution)
        for i in range(len(self.proficiencies)):
            key = i if same is None else same[i]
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

    def _evaluate_blocked(
        self, u: np.ndarray, theta: np.ndarray, kernel: SquaredExponentialARD
    ) -> tuple[float, np.ndarray, dict[str, float]]:
        """evaluate() without one distinct rows x inducing array: the kernel in row blocks,
        kept for the gradient pass up to _KEPT_ENTRIES, else formed again; the same terms
        (docs/lirl.md, 'Memory and the blocked objective')."""
        x = self.distinct_features
        y = x[self.inducing_distinct]
        fold, columns = self._inducing_fold, self.inducing_column
        base_yy = kernel(y, y)  # all entries noised, as K_ru's rows at the inducing rows
        chol, k_inv, k_inv_cubed, alpha, scaled_alpha = self._inducing_terms(
            base_yy[np.ix_(columns, columns)], kernel, u)
        folded_alpha = np.asarray(fold @ scaled_alpha.T)  # (distinct inducing, groups)
        blocks = self._row_blocks()
        kept = [kernel(x[b], y) for b in blocks] if len(x) * len(y) <= _KEPT_ENTRIES else None
        distinct_rewards = np.concatenate([
            (kernel(x[b], y) if kept is None else kept[i]) @ folded_alpha
            for i, b in enumerate(blocks)
        ])  # fmt: skip
        likelihood, gradients = self._likelihood(distinct_rewards[self.feature_group])

        grad_theta = np.zeros(len(theta))
        k_t_g = np.zeros((len(y), gradients.shape[1]))
        for i, b in enumerate(blocks):  # sum over rows of C * dK_ru, C = G alpha^T folded onto y
            base = kernel(x[b], y) if kept is None else kept[i]
            k_t_g += base.T @ gradients[b]
            grad_theta += kernel.contract_gradient(gradients[b] @ folded_alpha.T, base, x[b], y)
        self._leverage_terms = (k_t_g[columns], alpha)  # for core.proficiency
        d_alpha = (k_t_g[columns] * self.group_correlation.T).sum(axis=1)

        gp, prior, grad_u, grad_uu, grad_duplicates = self._gp_terms(
            u, kernel, chol, k_inv, k_inv_cubed, alpha, d_alpha)
        grad_theta += kernel.contract_gradient_inducing(grad_uu, base_yy, y, fold)
        grad_theta += grad_duplicates
        parts = {"likelihood": likelihood, "gp": gp, "prior": prior}
        return likelihood + gp + prior, np.concatenate([grad_u, grad_theta]), parts

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        """Negated for minimisation; non-finite values become a large finite penalty."""
        try:
            value, gradient, _ = self.evaluate(params)
        except (np.linalg.LinAlgError, FloatingPointError):
            return 1e30, np.zeros_like(params)
        if not np.isfinite(value) or not np.all(np.isfinite(gradient)):
            return 1e30, np.zeros_like(params)
        return -value, -gradient

    def initial_params(
        self, u: np.ndarray, beta: float = INITIAL_BETA, lam: float = INITIAL_LAMBDA
    ) -> np.ndarray:
        n_lambda = self.features.shape[1]
        return np.concatenate([u, [np.log(beta)], np.full(n_lambda, np.log(lam))])


#: L-BFGS memory: corrections kept (docs/lirl.md, 'L-BFGS memory').
LBFGS_MEMORY = 40


def _minimize(
    objective: LIRLObjective, x0: np.ndarray, max_iterations: int, ftol: float, gtol: float
):
    return minimize(
        objective,
        x0,
        jac=True,
        method="L-BFGS-B",
        bounds=objective.bounds(),
        options={"maxiter": max_iterations, "ftol": ftol, "gtol": gtol, "maxcor": LBFGS_MEMORY},
    )


def _fit_lirl(
    problem: IRLProblem,
    *,
    restarts: int = 5,
    scheme: RestartScheme = "toolkit",
    inducing_leverage: float = 1.0,
    n_inducing: int = DEFAULT_INDUCING,
    max_inducing: int | None = None,
    random_inducing: int = 0,
    inducing_rows: InducingRows = "auto",
    inducing_budget: int = INDUCING_BUDGET,
    inducing_tolerance: float = PIVOT_TOLERANCE,
    solver_tol: float = 1e-6,
    restart_solver_tol: float = 1e-4,
    restart_iterations: int = 10,
    max_iterations: int = 500,
    tight_ftol: float = 1e-6,
    warm_ftol: float = 1e-5,
    estimate_proficiency: bool = False,
    proficiency_prior: float = 1.0,
) -> FitResult:
    """Fit LIRL to all proficiency groups (how the defaults were chosen: docs/lirl.md,
    'Fit schedule').

    Args:
        restarts: random starts u ~ U(0, 1) of scheme "toolkit" (5).
        scheme: "toolkit": the loose restarts, a restart from the best, then a tight final
            run; "single": one tight run from u = 0 ("toolkit").
        inducing_leverage: leverage of the inducing states, the expert's +1 (1.0).
        n_inducing: inducing states: every visited one, random unvisited ones up to this (64).
        max_inducing: a cap on the visited inducing states, or None for no cap (None).
        random_inducing: random unvisited inducing states added however many are visited (0).
        inducing_rows: "states": the toolkit's every visited state; "distinct": one inducing
            state per distinct feature row (max_inducing then unused); "auto": distinct once
            more than DISTINCT_ROWS_FROM states are visited, and "pivoted" once more than
            inducing_budget distinct rows are; "pivoted": at most inducing_budget visited rows
            by pivoted Cholesky of the initial kernel, continued at the restarts' ("auto").
        inducing_budget: most inducing rows "pivoted" selects (512).
        inducing_tolerance: "pivoted" stops once every visited row's residual prior variance
            is at most this fraction of beta (1e-3).
        solver_tol: soft-Bellman residual of the final run (1e-6).
        restart_solver_tol: soft-Bellman residual of the loose runs (1e-4).
        restart_iterations: L-BFGS iterations of each loose run (10).
        max_iterations: L-BFGS iterations of the final run (500).
        tight_ftol: L-BFGS ftol of the final run of a cold fit (1e-6).
        warm_ftol: L-BFGS ftol of the one run of a warm fit (1e-5).
        estimate_proficiency: learn each demonstrator's proficiency with the reward (groups by
            demonstrator id, else by label; NaN labels allowed); info["proficiency_estimates"]
            (core.algorithms.proficiency, docs/lirl.md 'Estimated proficiencies') (False: the
            paper).
        proficiency_prior: strength of the prior holding estimates near their labels (1.0).

    With init (an earlier LIRLModel result on features as wide) the fit continues from it: the
    old inducing states are kept, new visited states join, u starts at the old model's
    prediction (pivoted and distinct: at outputs giving the old reward exactly) and one run to
    warm_ftol follows.
    """
    mdp, features, counts, init = problem.mdp, problem.features, problem.counts, problem.init
    if counts.total == 0:
        raise ValueError(f"{problem.algorithm} needs at least one demonstration")
    _check_proficiency_options(counts, estimate_proficiency, proficiency_prior, inducing_leverage)
    if not isinstance(random_inducing, int | np.integer) or random_inducing < 0:
        raise ValueError(f"random_inducing must be a whole number >= 0, got {random_inducing!r}")
    if inducing_rows not in ("auto", "states", "distinct", "pivoted"):
        raise ValueError(
            f"inducing_rows must be auto, states, distinct or pivoted, got {inducing_rows!r}"
        )
    if not isinstance(inducing_budget, int | np.integer) or inducing_budget < 1:
        raise ValueError(f"inducing_budget must be a whole number >= 1, got {inducing_budget!r}")
    if not 0.0 < inducing_tolerance <= 1.0:  # as OPTIONS says (checked there for callers)
        raise ValueError(f"inducing_tolerance must lie in (0, 1], got {inducing_tolerance!r}")
    rng = np.random.default_rng(problem.seed)
    previous = init.model if init is not None and isinstance(init.model, LIRLModel) else None
    if previous is not None and previous.inducing_features.shape[1] != features.shape[1]:
        previous = None
    mode = _inducing_mode(inducing_rows, counts, features, inducing_budget)
    distinct = mode == "distinct"
    if mode == "pivoted":
        keep = None if previous is None else distinct_rows_of(previous.inducing_states, features)
        theta = None if previous is None else previous.theta  # the last fit's kernel
        inducing = pivoted_inducing_states(
            counts, features, inducing_budget, inducing_tolerance, keep, theta
        )
        if random_inducing and previous is None:
            inducing = _distinct_inducing(inducing, np.zeros(len(features)), features, rng, 0,
                                          random_inducing)  # fmt: skip
    elif previous is not None:
        visited = select_inducing_states(counts, features, rng, 0, max_inducing, 0, distinct)
        inducing = np.union1d(previous.inducing_states, visited)
        if distinct:  # the old states first: each keeps its row
            inducing = distinct_rows_of(
                np.concatenate([previous.inducing_states, visited]), features
            )
        elif max_inducing is not None and len(inducing) > max(max_inducing, n_inducing):
            inducing = select_inducing_states(
                counts, features, rng, n_inducing, max_inducing, random_inducing
            )
    else:
        inducing = select_inducing_states(
            counts, features, rng, n_inducing, max_inducing, random_inducing, distinct
        )
    multiplicity = None
    if mode in ("distinct", "pivoted"):  # the exact model's duplicates, collapsed
        pivot_theta = None if previous is None else previous.theta
        multiplicity = visited_multiplicity(inducing, counts, features, pivot_theta)
    if estimate_proficiency:
        from lirl_ros.core.algorithms.proficiency import (
            ProficiencyObjective,  # it builds on this module
        )

        estimates = None if init is None else init.info.get("proficiency_estimates")
        objective = ProficiencyObjective(mdp, features, counts.by_demonstrator(), inducing,
                                         solver_tol, proficiency_prior, estimates,
                                         inducing_multiplicity=multiplicity)  # fmt: skip
    else:
        objective = LIRLObjective(mdp, features, counts, inducing, inducing_leverage, solver_tol,
                                  inducing_multiplicity=multiplicity)  # fmt: skip

    if previous is not None and previous.soft_values and not estimate_proficiency:
        for solver, level in zip(objective.solvers, objective.proficiencies, strict=True):
            values = previous.soft_values.get(float(level))
            if values is not None and len(values) == mdp.n_states:
                solver.v = values.copy()
    if previous is not None:
        same_leverage = np.all(previous.inducing_leverage == inducing_leverage)
        u0 = (_same_reward_outputs(previous, inducing, features, objective.multiplicity)
              if mode in ("pivoted", "distinct") and same_leverage else None)  # fmt: skip
        if u0 is None:
            u0 = previous.predict(features[inducing], float(inducing_leverage))
        x0 = np.concatenate([u0, previous.theta])
        runs = [objective.complete(x0) if estimate_proficiency else x0]
    elif scheme == "single" or restarts <= 0:
        runs = [objective.initial_params(np.zeros(len(inducing)))]
    else:
        runs = [objective.initial_params(_restart_outputs(rng, objective.multiplicity,
                                                          len(inducing)))
                for _ in range(restarts)]  # fmt: skip

    iterations, flipped = 0, []
    if len(runs) > 1:
        objective.set_solver_tol(max(restart_solver_tol, solver_tol))
        loose = [_minimize(objective, x0, restart_iterations, 1e-5, 1e-4) for x0 in runs]
        iterations += sum(int(r.nit) for r in loose)
        best = min(loose, key=lambda r: r.fun)
        again = _minimize(objective, best.x, restart_iterations, 1e-5, 1e-4)
        iterations += int(again.nit)
        start = again.x if again.fun <= best.fun else best.x
        if estimate_proficiency:  # each group once more from the other side (core.proficiency)
            start, _, more, flipped = objective.flip_signs(
                lambda x0: _minimize(objective, x0, restart_iterations, 1e-5, 1e-4),
                start, min(again.fun, best.fun), restart_iterations,
            )  # fmt: skip
            iterations += more
        if mode == "pivoted" and not estimate_proficiency:  # rows for the fitted kernel
            objective, start, inducing = _repivot(
                objective, start, counts, inducing_budget, inducing_tolerance
            )
        objective.set_solver_tol(solver_tol)
    else:
        start = runs[0]
    final_ftol = warm_ftol if previous is not None else tight_ftol
    final = _minimize(objective, start, max_iterations, final_ftol, 1e-6)
    iterations += int(final.nit)

    final_x, value, estimated = final.x, float(-final.fun), {}
    if estimate_proficiency:
        final_x, value, estimated = objective.finish(final.x, value)
        estimated["proficiency_groups_flipped"] = flipped
    u, theta = objective.split(final_x)
    soft_values = {float(level): solver.v for level, solver in
                   zip(objective.proficiencies, objective.solvers, strict=True)}  # fmt: skip
    model = LIRLModel(inducing, features[inducing], objective.inducing_leverage, u, theta,
                      inducing_multiplicity=objective.multiplicity,
                      soft_values=None if estimate_proficiency else soft_values)  # fmt: skip
    reward = model.predict(features)
    if not np.all(np.isfinite(reward)):
        raise FloatingPointError(f"{problem.algorithm} produced a non-finite reward")
    return problem.result(
        reward,
        iterations=iterations,
        objective=value,
        converged=bool(final.success),
        model=model,
        variance=model.variance(features),
        info={
            "inducing_points": len(inducing),
            "inducing_rows": mode,
            "evaluations": objective.evaluations,
            "demonstrations_used": counts.total,
            "proficiency_groups": len(objective.proficiencies),
            "warm_start": previous is not None,
            "message": str(final.message),
            **estimated,
        },
    )


def _restart_outputs(
    rng: np.random.Generator, multiplicity: np.ndarray | None, m: int
) -> np.ndarray:
    """A toolkit restart's u ~ U(0, 1) per inducing state; collapsed, the exact model's start
    seen on the rows: each row's output the mean of its n states' draws (docs/lirl.md,
    'Restarts where the exact model starts')."""
    if multiplicity is None:
        return rng.uniform(0.0, 1.0, m)
    counts = multiplicity.astype(np.int64)
    draws = rng.uniform(0.0, 1.0, int(counts.sum()))
    return np.add.reduceat(draws, np.r_[0, np.cumsum(counts)[:-1]]) / counts


def _repivot(
    objective: LIRLObjective,
    params: np.ndarray,
    counts: DemonstrationCounts,
    budget: int,
    tolerance: float,
) -> tuple[LIRLObjective, np.ndarray, np.ndarray]:
    """More pivoted rows at the restarts' hyperparameters, the old ones kept, and params moved
    onto them with the same reward (docs/lirl.md, 'Re-pivoting at the fitted hyperparameters')."""
    features, old = objective.features, objective.inducing_states
    u, theta = objective.split(params)
    inducing = pivoted_inducing_states(counts, features, budget, tolerance, old, theta)
    if len(inducing) == len(old):
        return objective, params, old
    leverage = float(objective.inducing_leverage[0])
    restarts = LIRLModel(old, features[old], objective.inducing_leverage, u, theta,
                         inducing_multiplicity=objective.multiplicity)  # fmt: skip
    multiplicity = None
    if objective.multiplicity is not None:
        multiplicity = visited_multiplicity(inducing, counts, features, theta)
    u_moved = _same_reward_outputs(restarts, inducing, features, multiplicity)
    objective_moved = LIRLObjective(objective.mdp, features, counts, inducing, leverage,
                                    objective.solvers[0].tol,
                                    inducing_multiplicity=multiplicity)  # fmt: skip
    objective_moved.solvers = objective.solvers  # their last values and factors
    objective_moved.evaluations = objective.evaluations
    return objective_moved, np.concatenate([u_moved, theta]), inducing


def _same_reward_outputs(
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
                      inducing_multiplicity=multiplicity)  # fmt: skip
    return grown._kernel_uu()[:, positions] @ model._alpha


def _inducing_mode(
    inducing_rows: InducingRows, counts: DemonstrationCounts, features: np.ndarray, budget: int
) -> str:
    """What "auto" means for these counts: states, distinct or pivoted (docs/lirl.md, 'Inducing
    rows')."""
    if inducing_rows != "auto":
        return inducing_rows
    if _visited_count(counts) <= DISTINCT_ROWS_FROM:
        return "states"
    visited = np.flatnonzero(counts.state_action.sum(axis=(0, 2)))
    rows = len(unique_rows(features[visited])[0])
    return "pivoted" if rows > budget else "distinct"


def _visited_count(counts: DemonstrationCounts) -> int:
    return int(np.count_nonzero(counts.state_action.sum(axis=(0, 2))))


#: The values each option takes (docs/algorithms.md lists them), checked before any fit.
OPTIONS = {
    "restarts": whole(0, 100),
    "scheme": choice("toolkit", "single"),
    "inducing_leverage": number(-1.0, 1.0),
    "n_inducing": whole(1, 1_000_000),
    "max_inducing": whole(1, 1_000_000, none=True),
    "random_inducing": whole(0, 1_000_000),
    "inducing_rows": choice("auto", "states", "distinct", "pivoted"),
    "inducing_budget": whole(1, 1_000_000),
    "inducing_tolerance": number(0.0, 1.0, open_low=True),
    "solver_tol": number(0.0, 1.0, open_low=True),
    "restart_solver_tol": number(0.0, 1.0, open_low=True),
    "restart_iterations": whole(1, 100_000),
    "max_iterations": whole(1, 100_000),
    "tight_ftol": number(0.0, 1.0, open_low=True),
    "warm_ftol": number(0.0, 1.0, open_low=True),
    "estimate_proficiency": flag(),
    "proficiency_prior": number(0.0, 1e6),
}
fit = irl_algorithm("lirl", options=OPTIONS)(_fit_lirl)


def _check_proficiency_options(
    counts: DemonstrationCounts, estimate: object, prior: object, inducing_leverage: float
) -> None:
    """ValueError for bad estimate_proficiency options, or unlabelled demos without it."""
    if not isinstance(estimate, bool):
        raise ValueError(f"estimate_proficiency must be true or false, got {estimate!r}")
    if isinstance(prior, bool) or not isinstance(prior, int | float) or not 0 <= prior < np.inf:
        raise ValueError(f"proficiency_prior must be a finite number >= 0, got {prior!r}")
    if estimate and inducing_leverage != 1.0:
        raise ValueError("estimate_proficiency needs inducing_leverage 1 (the expert's)")
    if not estimate and counts.unlabelled:
        raise ValueError(
            f"{counts.unlabelled} demonstration(s) have no proficiency label (NaN); only "
            "lirl with estimate_proficiency=true can use them"
        )


@irl_algorithm(
    "gpirl", extends=fit,
    without=("inducing_leverage", "estimate_proficiency", "proficiency_prior"),
)  # fmt: skip
def fit_gpirl(problem: IRLProblem, **options: object) -> FitResult:
    """GPIRL: LIRL (its options but the leverage, fixed at +1) on the proficiency-1
    demonstrations only: the same code path."""
    experts = problem.counts.at(1.0)
    if experts.total == 0:
        raise ValueError("GPIRL needs at least one demonstration with proficiency 1")
    return _fit_lirl(problem.with_counts(experts), inducing_leverage=1.0, **options)
