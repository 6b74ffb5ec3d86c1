"""Tabular MDP with sparse successors: the one engine every algorithm shares.

Transitions are stored as S x A x K arrays of successor indices and probabilities (K = the most
successors any (state, action) has), and once as a sparse (S*A) x S matrix so that the backup
``E[V(s') | s, a]`` is a single sparse mat-vec. Rewards are state-only, r(s), as in objectworld.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import reduce

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee, shortest_path

from lirl_ros.core.engine.cancel import check_cancelled

__all__ = [
    "MDP",
    "BandedLU",
    "HardSolution",
    "PermutedLU",
    "SoftSolution",
    "WarmSoftSolver",
    "logsumexp_rows",
    "one_hot",
]

#: SuperLU's own fill-reducing ordering, one of the two candidates _SparseLayout measures (the
#: other is nested_dissection_order); both depend only on the sparsity, so once per MDP.
_ORDERING = "COLAMD"
#: Nested dissection stops splitting parts of at most this many states (how it was chosen:
#: docs/lirl.md, 'Sparse LU order and nested dissection').
DISSECTION_LEAF = 16

#: Largest bandwidth (in natural or reverse Cuthill-McKee order, whichever is narrower) for
#: which I - gamma P_pi^T is factorised as a band (LAPACK gbtrf) instead of by SuperLU
#: (docs/lirl.md, 'Band LU').
BANDED_MAX_BANDWIDTH = 48
#: A chord step (stale factor) must shrink the soft-Bellman residual by this factor, or the
#: system is refactorised at the current policy (docs/lirl.md, 'Soft-Bellman solves by
#: chord-Newton steps').
CHORD_CONTRACTION = 0.25
#: The occupancy solve's relative residual, in units of the soft solve's tolerance
#: (docs/lirl.md, 'Occupancy refinement').
OCCUPANCY_RTOL = 1.0


def logsumexp_rows(q: np.ndarray) -> np.ndarray:
    """log sum_a exp q[s, a], stabilised; faster than scipy's general version.

    numpy reduces along a short trailing axis slowly, so the row max is an elementwise maximum
    of the columns and the row sum a matrix-vector product (docs/lirl.md, 'Row logsumexp').
    """
    peak = reduce(np.maximum, q.T)
    return peak + np.log(np.exp(q - peak[:, None]) @ np.ones(q.shape[1]))


@dataclass(frozen=True)
class SoftSolution:
    """Soft (MaxEnt) Bellman solution: Q(s,a), V(s) = log sum_a exp Q(s,a), pi = exp(Q - V)."""

    q: np.ndarray
    v: np.ndarray
    policy: np.ndarray
    iterations: int


@dataclass(frozen=True)
class HardSolution:
    """Optimal deterministic policy of ordinary value iteration (ties go to the lowest action)."""

    q: np.ndarray
    v: np.ndarray
    actions: np.ndarray
    iterations: int

    @property
    def policy(self) -> np.ndarray:
        """The deterministic policy as an S x A one-hot matrix."""
        return one_hot(self.actions, self.q.shape[1])


def one_hot(actions: np.ndarray, n_actions: int) -> np.ndarray:
    """S x A matrix with a one at (s, actions[s]): a deterministic policy as a stochastic one."""
    pi = np.zeros((len(actions), n_actions))
    pi[np.arange(len(actions)), actions] = 1.0
    return pi


@dataclass(frozen=True, eq=False)
class MDP:
    """A finite MDP with state rewards; built once, shared by every solver and algorithm."""

    successors: np.ndarray
    probabilities: np.ndarray
    discount: float
    #: How far each action moves, in cells (None: every move one cell): a goal-conditioned
    #: step's cost scales with it (core.engine.goals), so a diagonal move costs sqrt 2.
    step_lengths: np.ndarray | None = None
    _transition: sp.csr_matrix = field(init=False, repr=False)
    _transition_t: sp.csr_matrix = field(init=False, repr=False)
    #: The occupancy solver's layout, built on first use (_system): goal-conditioned fits on
    #: large maps never solve the wandering model's system, and its build is most of an MDP's.
    _layout: _SparseLayout | _BandLayout | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        succ = np.ascontiguousarray(self.successors, dtype=np.int64)
        prob = np.ascontiguousarray(self.probabilities, dtype=np.float64)
        if succ.ndim != 3 or succ.shape != prob.shape:
            raise ValueError(
                f"successors {succ.shape} and probabilities {prob.shape} must be equal S x A x K"
            )
        n_states = succ.shape[0]
        if succ.size and (succ.min() < 0 or succ.max() >= n_states):
            raise ValueError(f"successor indices must lie in [0, {n_states})")
        if not np.all(np.isfinite(prob)) or prob.min(initial=0.0) < 0:
            raise ValueError("probabilities must be finite and non-negative")
        if not np.allclose(prob.sum(axis=2), 1.0, atol=1e-6):
            raise ValueError("probabilities must sum to 1 over successors for every (s, a)")
        if not 0.0 <= self.discount < 1.0:
            raise ValueError(f"discount must lie in [0, 1), got {self.discount}")
        n_actions, k = succ.shape[1], succ.shape[2]
        if self.step_lengths is not None:
            lengths = np.array(self.step_lengths, dtype=np.float64)
            if lengths.shape != (n_actions,) or not np.all(np.isfinite(lengths)) or (
                    lengths.min(initial=0.0) < 0):
                raise ValueError(f"step_lengths must be {n_actions} finite lengths >= 0, got "
                                 f"{lengths.shape}")
            lengths.flags.writeable = False
            object.__setattr__(self, "step_lengths", lengths)
        object.__setattr__(self, "successors", succ)
        object.__setattr__(self, "probabilities", prob)
        rows = np.repeat(np.arange(n_states * n_actions), k)
        transition = sp.csr_matrix(
            (prob.ravel(), (rows, succ.ravel())), shape=(n_states * n_actions, n_states)
        )
        transition.sum_duplicates()
        object.__setattr__(self, "_transition", transition)
        object.__setattr__(self, "_transition_t", transition.T.tocsr())

    @property
    def _system(self) -> _SparseLayout | _BandLayout:
        """The layout of I - gamma P_pi^T for occupancy solves (built once, on first use)."""
        layout = self._layout
        if layout is None:
            layout = _system_layout(self.successors, self.probabilities)
            object.__setattr__(self, "_layout", layout)
        return layout

    @property
    def n_states(self) -> int:
        return int(self.successors.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.successors.shape[1])

    @property
    def transition(self) -> sp.csr_matrix:
        """T as a sparse (S*A) x S matrix: row s*A + a holds T(. | s, a)."""
        return self._transition

    @property
    def transition_t(self) -> sp.csr_matrix:
        """T^T in CSR (S x S*A): pushes per-(state, action) weights to successor states."""
        return self._transition_t

    def apply_system(self, policy: np.ndarray, x: np.ndarray) -> np.ndarray:
        """(I - gamma P_pi^T) x without assembling the matrix: x - gamma T^T (pi * x)."""
        return x - self.discount * (self._transition_t @ (policy * x[:, None]).ravel())

    def expected_next(self, values: np.ndarray) -> np.ndarray:
        """E[values(s') | s, a] as an S x A array (values may be S or S x B)."""
        out = self._transition @ values
        return out.reshape((self.n_states, self.n_actions) + values.shape[1:])

    # ------------------------------------------------------------------ solvers
    def soft_q(self, reward: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Q = r + gamma E[V(s')]: every solver's backup, where a cancelled fit stops."""
        check_cancelled()
        return reward[:, None] + self.discount * self.expected_next(v)

    def solve_soft(
        self,
        reward: np.ndarray,
        tol: float = 1e-8,
        max_iterations: int = 10_000,
        v_init: np.ndarray | None = None,
        method: str = "newton",
    ) -> SoftSolution:
        """Soft Bellman solution to a residual max |B(V) - V| < tol.

        method "newton" is soft policy iteration (Newton's method on V = B(V)): each step one
        sparse solve, monotone from any start and quadratic near the fixed point, so a warm
        start (v_init, e.g. the previous solve in an optimiser) costs one or two solves.
        method "iterate" is plain soft value iteration, the reference implementation.
        """
        if method == "newton":
            return self._solve_soft_newton(reward, tol, max_iterations, v_init)
        if method != "iterate":
            raise ValueError(f"method must be 'newton' or 'iterate', got {method!r}")
        reward = np.asarray(reward, dtype=np.float64)
        v = np.zeros(self.n_states) if v_init is None else np.array(v_init, dtype=np.float64)
        for iteration in range(1, max_iterations + 1):  # noqa: B007 (used after the loop)
            q = self.soft_q(reward, v)
            v_new = logsumexp_rows(q)
            delta = np.max(np.abs(v_new - v))
            v = v_new
            if delta < tol:
                break
        q = self.soft_q(reward, v)
        v = logsumexp_rows(q)
        return SoftSolution(q=q, v=v, policy=np.exp(q - v[:, None]), iterations=iteration)

    def _solve_soft_newton(
        self, reward: np.ndarray, tol: float, max_iterations: int, v_init: np.ndarray | None
    ) -> SoftSolution:
        reward = np.asarray(reward, dtype=np.float64)
        v = np.zeros(self.n_states) if v_init is None else np.array(v_init, dtype=np.float64)
        for iteration in range(1, max_iterations + 1):  # noqa: B007 (used after the loop)
            q = self.soft_q(reward, v)
            v_backup = logsumexp_rows(q)
            if np.max(np.abs(v_backup - v)) < tol:
                break
            policy = np.exp(q - v_backup[:, None])
            # (I - gamma P_pi) V_next = B(V) - gamma P_pi V: the system's transpose.
            rhs = v_backup - self.discount * (self.expected_next(v) * policy).sum(axis=1)
            v = self.occupancy_solver(policy).solve(rhs, trans="T")
        q = self.soft_q(reward, v)
        v = logsumexp_rows(q)
        return SoftSolution(q=q, v=v, policy=np.exp(q - v[:, None]), iterations=iteration)

    def solve_hard(
        self, reward: np.ndarray, tol: float = 1e-10, max_iterations: int = 10_000
    ) -> HardSolution:
        """Value iteration; the greedy policy of the converged Q (first action on ties)."""
        reward = np.asarray(reward, dtype=np.float64)
        v = np.zeros(self.n_states)
        for iteration in range(1, max_iterations + 1):  # noqa: B007 (used after the loop)
            q = self.soft_q(reward, v)
            v_new = q.max(axis=1)
            delta = np.max(np.abs(v_new - v))
            v = v_new
            if delta < tol:
                break
        q = self.soft_q(reward, v)
        # Round so that actions equal up to solver noise tie, and ties break deterministically.
        scale = max(1.0, float(np.max(np.abs(q))))
        q_rounded = np.round(q / (scale * tol * 100.0)) if tol > 0 else q
        return HardSolution(
            q=q, v=q.max(axis=1), actions=np.argmax(q_rounded, axis=1), iterations=iteration
        )

    # -------------------------------------------------------------- occupancy
    def occupancy(self, policy: np.ndarray, start: np.ndarray) -> np.ndarray:
        """Discounted state occupancy x solving (I - gamma P_pi^T) x = start, exactly (one LU).

        start may be S or S x B (several right-hand sides share one factorisation).
        """
        return self.occupancy_solver(policy).solve(np.asarray(start, dtype=np.float64))

    def occupancy_solver(self, policy: np.ndarray) -> PermutedLU | BandedLU:
        """LU of (I - gamma P_pi^T); solve(b) gives occupancies, solve(b, 'T') values.

        A band LU where the MDP's bandwidth is small (grids), a sparse LU otherwise.
        """
        return self._system.factor(
            np.asarray(policy, dtype=np.float64), self.probabilities, self.discount
        )

    def value(
        self, policy: np.ndarray, reward: np.ndarray, start: np.ndarray | None = None
    ) -> float:
        """Expected discounted return of a policy from a start distribution (uniform default)."""
        if start is None:
            start = np.full(self.n_states, 1.0 / self.n_states)
        return float(self.occupancy(policy, start) @ reward)

    # --------------------------------------------------------------- sampling
    def sample_successors(
        self, states: np.ndarray, actions: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """One successor per (state, action) pair, drawn from T(. | s, a)."""
        probs = self.probabilities[states, actions]
        cumulative = np.cumsum(probs, axis=1)
        draws = rng.random(len(states))[:, None] * cumulative[:, -1:]
        index = np.minimum((draws >= cumulative).sum(axis=1), probs.shape[1] - 1)
        return self.successors[states, actions, index]


class PermutedLU:
    """Sparse LU of A[p][:, p] for a fill-reducing order p fixed per MDP; solves with A itself.

    The same order serves every policy (the sparsity does not change), so SuperLU factorises
    in natural order and skips its ordering step: about half the cost of a factorisation that
    orders afresh, with the same fill. The system is column diagonally dominant (each column
    is a row of I - gamma P_pi), so partial pivoting keeps the diagonal and the fill.
    """

    def __init__(self, permuted_matrix: sp.csc_matrix, order: np.ndarray) -> None:
        self._lu = spla.splu(permuted_matrix, permc_spec="NATURAL")
        self.order = order
        self.shape = permuted_matrix.shape

    def solve(self, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
        """x with A x = rhs (trans "N") or A^T x = rhs (trans "T"); rhs may be S x B."""
        solution = self._lu.solve(np.asarray(rhs, dtype=np.float64)[self.order], trans=trans)
        out = np.empty_like(solution)
        out[self.order] = solution
        return out


@dataclass(frozen=True)
class _SparseLayout:
    """Sparsity of A = I - gamma P_pi^T, which no policy changes: built once, refilled per policy.

    Column j of A is row j of I - gamma P_pi, so the CSR layout of the (s, s') pairs (diagonal
    included) read as CSC is A. It is stored symmetrically permuted, A[order][:, order], with a
    fill-reducing order, which is what PermutedLU factorises.
    """

    indptr: np.ndarray
    indices: np.ndarray
    slot: np.ndarray  # (S*A*K,) position in data of each (s, a, k) successor entry
    diagonal: np.ndarray  # position in data of each (s, s)
    n_states: int
    order: np.ndarray  # fill-reducing symmetric order

    @classmethod
    def build(cls, successors: np.ndarray, probabilities: np.ndarray) -> _SparseLayout:
        n_states, n_actions, k = successors.shape
        rows = np.repeat(np.arange(n_states), n_actions * k)
        pairs = rows * n_states + successors.ravel()
        diagonal_pairs = np.arange(n_states) * (n_states + 1)
        unique, inverse = np.unique(np.concatenate([pairs, diagonal_pairs]), return_inverse=True)
        columns, matrix_rows = unique // n_states, unique % n_states
        slot, diagonal = inverse[: len(pairs)], inverse[len(pairs) :]
        # One ordering for every policy, from the uniform policy's matrix (same sparsity).
        natural = cls(
            indptr=np.searchsorted(columns, np.arange(n_states + 1)).astype(np.int32),
            indices=matrix_rows.astype(np.int32),
            slot=slot,
            diagonal=diagonal,
            n_states=n_states,
            order=np.arange(n_states),
        )
        uniform = np.full((n_states, n_actions), 1.0 / n_actions)
        matrix = natural.assemble(uniform, probabilities, 0.5)
        colamd = spla.splu(matrix, permc_spec=_ORDERING)
        dissected = natural._permuted(
            columns, matrix_rows, nested_dissection_order((matrix + matrix.T).tocsr())
        )
        # The order whose LU has less fill: its factorisations and solves are that much faster.
        if dissected.fill(uniform, probabilities) < colamd.L.nnz + colamd.U.nnz:
            return dissected
        return natural._permuted(columns, matrix_rows, colamd.perm_c.argsort().astype(np.int64))

    def _permuted(
        self, columns: np.ndarray, matrix_rows: np.ndarray, order: np.ndarray
    ) -> _SparseLayout:
        """This (natural) layout symmetrically permuted: entries at (columns, matrix_rows)."""
        n_states = self.n_states
        # Entry (row r, column c) of A sits at (rank[r], rank[c]) of A[order][:, order].
        rank = np.empty(n_states, dtype=np.int64)
        rank[order] = np.arange(n_states)
        keys = rank[columns] * n_states + rank[matrix_rows]
        sorted_keys = np.sort(keys)
        to_permuted = np.searchsorted(sorted_keys, keys)
        return _SparseLayout(
            indptr=np.searchsorted(sorted_keys // n_states, np.arange(n_states + 1)).astype(
                np.int32
            ),
            indices=(sorted_keys % n_states).astype(np.int32),
            slot=to_permuted[self.slot],
            diagonal=to_permuted[self.diagonal],
            n_states=n_states,
            order=order,
        )

    def fill(self, policy: np.ndarray, probabilities: np.ndarray) -> int:
        """Entries of L and U in this layout's LU (the same for every policy: no pivoting)."""
        lu = spla.splu(self.assemble(policy, probabilities, 0.5), permc_spec="NATURAL")
        return int(lu.L.nnz + lu.U.nnz)

    def assemble(
        self, policy: np.ndarray, probabilities: np.ndarray, discount: float
    ) -> sp.csc_matrix:
        """This layout's matrix (A[order][:, order]) for a policy, in CSC."""
        weights = (policy[:, :, None] * probabilities).ravel()
        data = -discount * np.bincount(self.slot, weights=weights, minlength=len(self.indices))
        data[self.diagonal] += 1.0
        return sp.csc_matrix(
            (data, self.indices, self.indptr), shape=(self.n_states, self.n_states)
        )

    def factor(self, policy: np.ndarray, probabilities: np.ndarray, discount: float) -> PermutedLU:
        return PermutedLU(self.assemble(policy, probabilities, discount), self.order)


class BandedLU:
    """LAPACK band LU (gbtrf) of A[order][:, order]; solves with A itself.

    The system is column diagonally dominant, so partial pivoting swaps no rows and the band
    stays as narrow as the matrix's own. Without swaps L and U are plain band triangles, and a
    vector solves by two BLAS band triangular solves (tbsv) instead of gbtrs, which applies L
    column by column (bench/bench_engine.py times both).
    """

    def __init__(
        self, band: np.ndarray, lower: int, upper: int, order: np.ndarray | None
    ) -> None:
        """Factorise `band` in place; order None means the natural order."""
        self._lu, self._pivots, info = sla.lapack.dgbtrf(band, lower, upper, overwrite_ab=1)
        if info > 0:
            raise np.linalg.LinAlgError(f"band LU failed: U[{info - 1}, {info - 1}] is zero")
        if info < 0:
            raise ValueError(f"band LU: argument {-info} is invalid")
        self.lower, self.upper = lower, upper
        n_states = band.shape[1]
        self.shape = (n_states, n_states)
        self.order = order
        self._triangles: tuple[np.ndarray, np.ndarray] | None = None
        if np.array_equal(self._pivots, np.arange(n_states)):
            # No row swaps: rows lower..lower+upper hold U's band (the top `lower` rows only
            # gbtrf's unused fill), the rows from lower+upper L's multipliers below the diagonal.
            unit_lower = np.asfortranarray(self._lu[lower + upper :])
            upper_band = np.asfortranarray(self._lu[lower : lower + upper + 1])
            self._triangles = (unit_lower, upper_band)

    def solve(self, rhs: np.ndarray, trans: str = "N") -> np.ndarray:
        """x with A x = rhs (trans "N") or A^T x = rhs (trans "T"); rhs may be S x B."""
        rhs = np.asarray(rhs, dtype=np.float64)
        permuted = rhs if self.order is None else rhs[self.order]
        if self._triangles is not None and permuted.ndim == 1:
            unit_lower, upper_band = self._triangles
            band_solve = sla.blas.dtbsv
            if trans == "T":  # A^T = U^T L^T
                half = band_solve(self.upper, upper_band, permuted, lower=0, trans=1)
                solution = band_solve(self.lower, unit_lower, half, lower=1, trans=1, diag=1)
            else:  # A = L U
                half = band_solve(self.lower, unit_lower, permuted, lower=1, diag=1)
                solution = band_solve(self.upper, upper_band, half, lower=0)
        else:
            solution, info = sla.lapack.dgbtrs(
                self._lu, self.lower, self.upper, permuted, self._pivots, trans=int(trans == "T")
            )
            if info != 0:
                raise ValueError(f"band solve: argument {-info} is invalid")
        if self.order is None:
            return solution
        out = np.empty_like(solution)
        out[self.order] = solution
        return out


@dataclass(frozen=True)
class _BandLayout:
    """Where each transition of A = I - gamma P_pi^T lands in LAPACK band storage.

    A[i, j] (in the permuted order) sits at row lower + upper + i - j, column j of a
    (2 lower + upper + 1) x S Fortran array; the top `lower` rows hold gbtrf's fill.
    """

    slot: np.ndarray  # (S*A*K,) index of each (s, a, k) successor entry among `positions`
    positions: np.ndarray  # flat Fortran positions in the band of the distinct (s', s) pairs
    diagonal: np.ndarray  # flat position of each (s, s)
    lower: int
    upper: int
    n_states: int
    order: np.ndarray | None  # None: natural order (no permutation in solves)

    @classmethod
    def build(
        cls, successors: np.ndarray, order: np.ndarray, lower: int, upper: int
    ) -> _BandLayout:
        n_states = successors.shape[0]
        height = 2 * lower + upper + 1
        rows, columns = _permuted_entries(successors, order)
        positions, slot = np.unique(
            columns * height + lower + upper + rows - columns, return_inverse=True
        )
        return cls(
            slot=slot.ravel(),
            positions=positions,
            diagonal=np.arange(n_states) * height + lower + upper,
            lower=lower,
            upper=upper,
            n_states=n_states,
            order=None if np.array_equal(order, np.arange(n_states)) else order,
        )

    def factor(self, policy: np.ndarray, probabilities: np.ndarray, discount: float) -> BandedLU:
        height = 2 * self.lower + self.upper + 1
        weights = (policy[:, :, None] * probabilities).ravel()
        data = np.zeros(height * self.n_states)
        data[self.positions] = -discount * np.bincount(
            self.slot, weights=weights, minlength=len(self.positions)
        )
        data[self.diagonal] += 1.0
        band = data.reshape(self.n_states, height).T  # Fortran-ordered view
        return BandedLU(band, self.lower, self.upper, self.order)


def nested_dissection_order(pattern: sp.csr_matrix, leaf: int = DISSECTION_LEAF) -> np.ndarray:
    """A fill-reducing symmetric order by level-set nested dissection (George, 1973).

    Each connected part larger than `leaf` is split by the middle breadth-first level from a
    pseudo-peripheral state (its members touching only the near side join the near side); the
    two sides come first, the separator last, recursively. All parts of one depth are split
    together (one breadth-first search from a source joined to every part), so the cost is a
    few graph passes per depth. pattern: symmetric sparsity (values unused).
    """
    graph = sp.csr_matrix(pattern, copy=True)
    graph.setdiag(0)
    graph.eliminate_zeros()
    graph.data = np.ones(len(graph.data))
    n_states = graph.shape[0]
    rows = np.repeat(np.arange(n_states), np.diff(graph.indptr))
    active = np.ones(n_states, dtype=bool)
    keys: list[np.ndarray] = []  # per depth: component, then side (0 near, 1 beyond, 2 separator)
    while active.any():
        inside = active[rows] & active[graph.indices]
        # the links among active states, filtered in CSR order (no re-sort)
        indptr = np.zeros(n_states + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows[inside], minlength=n_states), out=indptr[1:])
        within = sp.csr_matrix((np.ones(int(inside.sum())), graph.indices[inside], indptr),
                               shape=graph.shape)
        _, part = connected_components(within, directed=False)
        part = np.where(active, part, -1)
        size = np.bincount(part[active], minlength=part.max() + 1)
        active &= size[np.maximum(part, 0)] > leaf
        keys.append(np.where(part >= 0, part, 0))
        if not active.any():
            break
        seeds = _first_per_part(np.flatnonzero(active), part)
        far = _farthest_per_part(within, part, active, seeds)
        far = _farthest_per_part(within, part, active, far)
        level = _levels_from(within, part, active, far)
        middle = _middle_level(level, part, active)
        top = np.zeros(part.max() + 1, dtype=np.int64)
        np.maximum.at(top, part[active], level[active])
        splits = active & (middle[part] > 0) & (middle[part] < top[part])
        near = splits & (level < middle[part])
        beyond = splits & (level > middle[part])
        separator = splits & (level == middle[part])
        touches_beyond = within @ beyond.astype(np.float64) > 0
        near |= separator & ~touches_beyond
        separator &= touches_beyond
        keys.append(np.where(beyond, 1, 0) + np.where(separator, 2, 0))
        active &= splits & ~separator  # parts that cannot be split stay whole, as leaves
    keys.append(np.arange(n_states))
    return np.lexsort(keys[::-1]).astype(np.int64)


def _first_per_part(states: np.ndarray, part: np.ndarray) -> np.ndarray:
    """The lowest-numbered state of each part among `states` (sorted)."""
    _, first = np.unique(part[states], return_index=True)
    return states[first]


def _levels_from(
    within: sp.csr_matrix, part: np.ndarray, active: np.ndarray, sources: np.ndarray
) -> np.ndarray:
    """Breadth-first level of each active state from its part's source (parts unlinked)."""
    n_states = within.shape[0]
    # state n_states: the joint source, its row linking it to every part's source; `within`
    # is symmetric, so a directed search from it reaches what an undirected one would
    joined = sp.csr_matrix(
        (np.ones(within.nnz + len(sources)), np.r_[within.indices, sources],
         np.r_[within.indptr, within.nnz + len(sources)]),
        shape=(n_states + 1, n_states + 1),
    )
    distance = shortest_path(joined, unweighted=True, indices=n_states, directed=True)
    level = np.where(active, distance[:n_states] - 1.0, 0.0)
    return np.nan_to_num(level, posinf=0.0).astype(np.int64)


def _farthest_per_part(
    within: sp.csr_matrix, part: np.ndarray, active: np.ndarray, sources: np.ndarray
) -> np.ndarray:
    """For each part, the active state farthest from its source (the lowest on ties)."""
    level = _levels_from(within, part, active, sources)
    states = np.flatnonzero(active)
    by_distance = states[np.lexsort((states, -level[states], part[states]))]
    return _first_per_part(by_distance, part)


def _middle_level(level: np.ndarray, part: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Per part, the first level by which half its states are reached."""
    states = np.flatnonzero(active)
    ordered = states[np.lexsort((level[states], part[states]))]
    labels = part[ordered]
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    sizes = np.diff(np.r_[starts, len(ordered)])
    middle = np.zeros(part.max() + 1, dtype=np.int64)
    middle[labels[starts]] = level[ordered[starts + (sizes + 1) // 2 - 1]]
    return middle


def _permuted_entries(
    successors: np.ndarray, order: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Row and column in A[order][:, order] of each (s, a, k) successor entry of A: entry
    (s', s) of A = I - gamma P_pi^T, s' the successor."""
    n_states, n_actions, k = successors.shape
    rank = np.empty(n_states, dtype=np.int64)
    rank[order] = np.arange(n_states)
    return rank[successors.ravel()], rank[np.repeat(np.arange(n_states), n_actions * k)]


def _bandwidths(successors: np.ndarray, order: np.ndarray) -> tuple[int, int]:
    """(lower, upper) bandwidth of A = I - gamma P_pi^T in a symmetric order."""
    rows, columns = _permuted_entries(successors, order)
    offsets = rows - columns
    return int(offsets.max(initial=0)), int(-offsets.min(initial=0))


def _system_layout(
    successors: np.ndarray, probabilities: np.ndarray
) -> _SparseLayout | _BandLayout:
    """A band layout if some order (natural or reverse Cuthill-McKee) makes the band narrow."""
    n_states = successors.shape[0]
    natural = np.arange(n_states)
    pattern = sp.csr_matrix(
        (
            np.ones(successors.size),
            (np.repeat(natural, successors.shape[1] * successors.shape[2]), successors.ravel()),
        ),
        shape=(n_states, n_states),
    )
    rcm = reverse_cuthill_mckee((pattern + pattern.T).tocsr(), symmetric_mode=True)
    candidates = [
        (_bandwidths(successors, order), np.asarray(order, dtype=np.int64))
        for order in (natural, rcm)
    ]
    widths, order = min(candidates, key=lambda pair: max(pair[0]))
    if max(widths) <= BANDED_MAX_BANDWIDTH:
        return _BandLayout.build(successors, order, *widths)
    return _SparseLayout.build(successors, probabilities)


class WarmSoftSolver:
    """Soft-Bellman solves for a sequence of nearby rewards (an optimiser's iterates).

    Keeps the last value function and one LU of I - gamma P_pi^T. A solve runs
    chord-Newton steps with that factor (one triangular solve each); only when they contract
    too slowly is the system refactorised at the current policy (a true Newton step). The
    gradient's occupancy solve is refined to `tol` with the same factor as preconditioner. For
    small changes in the reward a solve costs a few triangular solves instead of a
    factorisation; the results match MDP.solve_soft / MDP.occupancy to the tolerance.
    """

    def __init__(self, mdp: MDP, tol: float = 1e-8, max_iterations: int = 200) -> None:
        self.mdp = mdp
        self.tol = tol
        self.max_iterations = max_iterations
        self.v: np.ndarray | None = None
        self._factor: PermutedLU | BandedLU | None = None
        # The last occupancy and its start: an optimiser asks for the same start at nearby
        # policies, so the previous answer is a far better first guess than the stale factor's.
        self._occupancy: tuple[np.ndarray, np.ndarray] | None = None

    def _refactor(self, policy: np.ndarray) -> PermutedLU | BandedLU:
        self._factor = self.mdp.occupancy_solver(policy)
        return self._factor

    def adopt(self, other: WarmSoftSolver) -> None:
        """Continue from another solver's state on the same MDP (its values and its LU):
        a group whose reward equals the other's reuses its solution (core.proficiency)."""
        self.v, self._factor = other.v, other._factor

    def solve(self, reward: np.ndarray) -> SoftSolution:
        mdp = self.mdp
        reward = np.asarray(reward, dtype=np.float64)
        v = np.zeros(mdp.n_states) if self.v is None else self.v
        previous_residual = np.inf
        fresh = False
        for iteration in range(1, self.max_iterations + 1):  # noqa: B007 (used after the loop)
            q = mdp.soft_q(reward, v)
            v_backup = logsumexp_rows(q)
            difference = v_backup - v
            residual = float(np.max(np.abs(difference)))
            if residual < self.tol:
                break
            # Refactorise when the stale factor contracts too slowly; after a fresh factor allow
            # one chord step unless the residual grew (far from the fixed point a chord step can
            # undo each Newton step, a cycle that never converges).
            slow = residual > CHORD_CONTRACTION * previous_residual and (
                not fresh or residual > previous_residual
            )
            if self._factor is None or slow:
                self._refactor(np.exp(q - v_backup[:, None]))
                fresh = True
            else:
                fresh = False
            # Newton step with the (possibly stale) Jacobian: J^T dv = B(V) - V.
            v = v + self._factor.solve(difference, trans="T")
            previous_residual = residual
        self.v = v_backup
        # Q from the last iterate and V = logsumexp Q: within tol of the fixed point, and the
        # policy exp(Q - V) is exactly normalised (no extra backup needed).
        return SoftSolution(
            q=q, v=v_backup, policy=np.exp(q - v_backup[:, None]), iterations=iteration
        )

    def occupancy(self, policy: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(I - gamma P_pi^T) x = start, by iterative refinement with the cached factor.

        Refined to a relative residual of OCCUPANCY_RTOL x tol, starting from the last
        occupancy of the same start: the policy itself is only as exact as the soft solve
        (tol), so a tighter linear solve would not make the gradient more exact.
        """
        same_start = self._occupancy is not None and np.array_equal(self._occupancy[0], start)
        x = self._refine_occupancy(policy, start, self._occupancy[1] if same_start else None)
        kept_start = self._occupancy[0] if same_start else np.array(start, dtype=np.float64)
        self._occupancy = (kept_start, x.copy())  # a copy: callers may write to theirs
        return x

    def _refine_occupancy(
        self, policy: np.ndarray, start: np.ndarray, guess: np.ndarray | None
    ) -> np.ndarray:
        if self._factor is None:
            return self._refactor(policy).solve(start)
        x = self._factor.solve(start) if guess is None else guess
        scale = max(float(np.max(np.abs(start))), 1e-300)
        threshold = max(OCCUPANCY_RTOL * self.tol, 1e-14) * scale
        previous = np.inf
        for _ in range(self.max_iterations):
            residual = start - self.mdp.apply_system(policy, x)
            size = float(np.max(np.abs(residual)))
            if size <= threshold:
                return x
            if size > CHORD_CONTRACTION * previous:
                return self._refactor(policy).solve(start)
            x = x + self._factor.solve(residual)
            previous = size
        return self._refactor(policy).solve(start)
