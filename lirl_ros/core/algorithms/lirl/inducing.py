"""Where the GP's inducing outputs sit: the toolkit's every visited state, one state per
distinct feature row, or the rows pivoted Cholesky picks, and how many visited states each
collapsed row stands for (docs/lirl.md, 'Inducing rows', 'Pivoted inducing rows' and 'The exact
model, collapsed')."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from lirl_ros.core.algorithms.kernels import SquaredExponentialARD
from lirl_ros.core.algorithms.lirl import linalg
from lirl_ros.core.config import Settings, setting
from lirl_ros.core.engine.demos import DemonstrationCounts

__all__ = [
    "DISTINCT_ROWS_FROM",
    "InducingOptions",
    "InducingSet",
    "checked_multiplicity",
    "choose_inducing",
    "distinct_rows_of",
    "duplicate_diagonal",
    "inducing_mode",
    "pivoted_cholesky",
    "pivoted_inducing_states",
    "select_inducing_states",
    "unique_rows",
    "visited_multiplicity",
]

#: The toolkit's inducing target: every visited state, random unvisited ones up to this many.
DEFAULT_INDUCING = 64
#: inducing_rows "auto" puts inducing points on distinct feature rows once more than this many
#: states are visited; at most this many it keeps the toolkit's every-visited-state set, so no
#: 32x32 fit changes (docs/lirl.md, 'Inducing rows'). Read at call time, so a test may lower it.
DISTINCT_ROWS_FROM = 1024
#: inducing_rows "auto" (past DISTINCT_ROWS_FROM) pivots once more distinct rows than this are
#: visited, and "pivoted" never takes more (docs/lirl.md, 'Pivoted inducing rows').
INDUCING_BUDGET = 512
#: Pivoted Cholesky stops once no visited row keeps more than this fraction of its prior
#: variance unexplained by the inducing rows (docs/lirl.md, 'Pivoted inducing rows').
PIVOT_TOLERANCE = 1e-3
#: A residual prior variance at most this fraction of beta is rounding: the row is explained.
_EXPLAINED = 1e-12
#: The modes whose inducing rows stand for several visited states (with multiplicities).
COLLAPSED = ("distinct", "pivoted")


@dataclass(frozen=True)
class InducingOptions(Settings):
    """LIRL's options on the inducing set."""

    OWNER: ClassVar[str] = "lirl option"

    n_inducing: int = setting(
        DEFAULT_INDUCING, "inducing states: every visited one, random unvisited ones up to this",
        low=1, high=1_000_000)
    max_inducing: int | None = setting(
        None, "a cap on the visited inducing states, most distinct rows first (null: no cap)",
        low=1, high=1_000_000, none=True, kind="int")
    random_inducing: int = setting(
        0, "random unvisited inducing states added however many are visited",
        low=0, high=1_000_000)
    inducing_rows: str = setting(
        "auto", "states: every visited state; distinct: one state per feature row; pivoted: at "
        "most inducing_budget rows by pivoted Cholesky; auto: distinct past "
        f"{DISTINCT_ROWS_FROM} visited states, pivoted past inducing_budget rows",
        choices=("auto", "states", "distinct", "pivoted"))
    inducing_budget: int = setting(
        INDUCING_BUDGET, "most inducing rows pivoting selects", low=1, high=1_000_000)
    inducing_tolerance: float = setting(
        PIVOT_TOLERANCE, "pivoting stops once every visited row's unexplained prior variance "
        "is at most this fraction of beta", low=0.0, high=1.0, open_low=True)
    reward_level: str = setting(
        "auto", "the GP's constant part: learned (a constant kernel, so that features far "
        "from every inducing row get the learned level, not 0), zero (the paper's), auto: "
        "learned for goal-conditioned drives, whose step cost the level sets, zero for the "
        "paper's demonstrator, whose policy a constant does not change",
        choices=("auto", "learned", "zero"))


class FittedInducing(Protocol):
    """What a warm refit keeps of the last model: its inducing states and kernel."""

    inducing_states: np.ndarray
    theta: np.ndarray


@dataclass(frozen=True)
class InducingSet:
    """The inducing states of a fit, the mode that chose them and their multiplicities (None:
    one visited state each)."""

    states: np.ndarray
    mode: str
    multiplicity: np.ndarray | None

    @property
    def collapsed(self) -> bool:
        """Each row stands for the visited states on it (and, pivoted, near it)."""
        return self.mode in COLLAPSED


def choose_inducing(
    counts: DemonstrationCounts,
    features: np.ndarray,
    options: InducingOptions,
    rng: np.random.Generator,
    previous: FittedInducing | None = None,
) -> InducingSet:
    """The inducing set of a fit; a warm refit (previous) keeps the old states and adds the
    newly visited ones (pivoted: at the old kernel, the old rows forced first)."""
    mode = inducing_mode(options.inducing_rows, counts, features, options.inducing_budget)
    if mode == "pivoted":
        states = _pivoted_choice(counts, features, options, rng, previous)
    elif previous is not None:
        states = _grown_choice(counts, features, options, rng, previous, mode == "distinct")
    else:
        states = select_inducing_states(counts, features, rng, options.n_inducing,
                                        options.max_inducing, options.random_inducing,
                                        mode == "distinct")
    multiplicity = None
    if mode in COLLAPSED:  # the exact model's duplicates, collapsed
        theta = None if previous is None else previous.theta
        multiplicity = visited_multiplicity(states, counts, features, theta)
    return InducingSet(states, mode, multiplicity)


def _pivoted_choice(
    counts: DemonstrationCounts,
    features: np.ndarray,
    options: InducingOptions,
    rng: np.random.Generator,
    previous: FittedInducing | None,
) -> np.ndarray:
    """Pivoted rows (a warm refit: the old rows first, at the last fit's kernel), plus
    random_inducing random new rows in a cold fit."""
    keep = None if previous is None else distinct_rows_of(previous.inducing_states, features)
    theta = None if previous is None else previous.theta
    states = pivoted_inducing_states(counts, features, options.inducing_budget,
                                     options.inducing_tolerance, keep, theta)
    if options.random_inducing and previous is None:
        states = _distinct_inducing(states, np.zeros(len(features)), features, rng, 0,
                                    options.random_inducing)
    return states


def _grown_choice(
    counts: DemonstrationCounts,
    features: np.ndarray,
    options: InducingOptions,
    rng: np.random.Generator,
    previous: FittedInducing,
    distinct: bool,
) -> np.ndarray:
    """A warm refit's states: the old ones and every visited one (distinct: the old states
    first, each keeping its row); past max_inducing, a fresh capped selection."""
    old = previous.inducing_states
    visited = select_inducing_states(counts, features, rng, 0, options.max_inducing, 0, distinct)
    if distinct:
        return distinct_rows_of(np.concatenate([old, visited]), features)
    states = np.union1d(old, visited)
    cap = options.max_inducing
    if cap is not None and len(states) > max(cap, options.n_inducing):
        return select_inducing_states(counts, features, rng, options.n_inducing, cap,
                                      options.random_inducing)
    return states


def visits_of(counts: DemonstrationCounts, n_states: int) -> np.ndarray:
    """How often the demonstrations visit each state (all groups together)."""
    return counts.state_action.sum(axis=(0, 2)) if counts.total else np.zeros(n_states)


def inducing_mode(
    inducing_rows: str, counts: DemonstrationCounts, features: np.ndarray, budget: int
) -> str:
    """What "auto" means for these counts: states, distinct or pivoted (docs/lirl.md, 'Inducing
    rows')."""
    if inducing_rows != "auto":
        return inducing_rows
    visited = np.flatnonzero(visits_of(counts, len(features)))
    if len(visited) <= DISTINCT_ROWS_FROM:
        return "states"
    rows = len(unique_rows(features[visited])[0])
    return "pivoted" if rows > budget else "distinct"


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
    visits = visits_of(counts, n_states)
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
    visits = visits_of(counts, len(features))
    visited = np.flatnonzero(visits > 0)
    rows = unique_rows(features)[2]
    candidates = _first_per_row(visited[np.argsort(-visits[visited], kind="stable")], rows)
    forced = 0
    if keep is not None and len(keep):
        keep = np.asarray(keep, dtype=np.int64)
        candidates = candidates[~np.isin(rows[candidates], rows[keep])]
        candidates = np.concatenate([keep, candidates])
        forced = len(keep)
    kernel = _pivoting_kernel(theta, features.shape[1])
    picked = pivoted_cholesky(features[candidates], kernel, budget, tolerance, forced)
    return np.sort(candidates[picked])


def _pivoting_kernel(theta: np.ndarray | None, width: int) -> SquaredExponentialARD:
    """SE-ARD at log hyperparameters theta (None: the initial ones), without position noise:
    the kernel rows are pivoted and assigned in."""
    if theta is None:
        return SquaredExponentialARD.initial(width, 0.0)
    return SquaredExponentialARD.from_theta(theta[:width + 1], 0.0)  # the constant part aside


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
    visited = np.flatnonzero(visits_of(counts, len(features)))
    rows = unique_rows(features)[2]
    per_row = np.bincount(rows[visited], minlength=rows.max() + 1)
    multiplicity = per_row[rows[inducing]].astype(np.float64)
    left_out = np.setdiff1d(np.unique(rows[visited]), rows[inducing])
    if len(left_out):
        stand_ins = _first_per_row(visited, rows)  # one visited state per row
        stand_ins = stand_ins[np.isin(rows[stand_ins], left_out)]
        kernel = _pivoting_kernel(theta, features.shape[1])
        for block in linalg.row_blocks(len(stand_ins), len(inducing)):
            part = stand_ins[block]
            nearest = np.argmax(kernel(features[part], features[inducing]), axis=1)
            multiplicity += np.bincount(nearest, weights=per_row[rows[part]],
                                        minlength=len(inducing))
    return np.maximum(multiplicity, 1.0)


def distinct_rows_of(states: np.ndarray, features: np.ndarray) -> np.ndarray:
    """`states` cut to the first of each feature row (a warm refit keeps its old states first)."""
    states = np.asarray(states, dtype=np.int64)
    rows = unique_rows(features[states])[2]
    return np.sort(states[_first_per_row(np.arange(len(states)), rows)])


def duplicate_diagonal(kernel: SquaredExponentialARD, multiplicity: np.ndarray) -> np.ndarray:
    """What K_uu's diagonal loses when each inducing row stands for n duplicated states:
    beta (1 - c) (1 - 1/n), c the position-noise factor (docs/lirl.md, 'The exact model,
    collapsed')."""
    return kernel.beta * (1.0 - kernel.noise_factor()) * (1.0 - 1.0 / multiplicity)
