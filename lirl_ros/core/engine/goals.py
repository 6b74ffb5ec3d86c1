"""Goal-conditioned demonstrations: a drive is a path to where it was going, scored among all
paths from its start to its goal.

The paper's demonstrator wanders forever under a discounted reward, so a drive's route says as
much about where it was heading as about what the cells are worth. Here a demonstration with a
goal g is a path s_0 .. s_T of unit moves (the MDP's intended successors; no move stays) and

    P(path | s_0, g) = prod_t w(s_t) / G(s_0, g),   w(s) = gamma_g sigmoid(r(s)) / d,

G = (I - M)^-1 with M = diag(w) Adj summing every path from s_0 to g (d: the most moves any
state has, so each row of M sums below 1 and every path sum converges, whatever r). Where the
MDP's moves have lengths (a map's diagonal moves, MDP.step_lengths), a move of length l out of
s weighs w(s)^l: it costs l times the cell's step cost, as a planner prices it. This is
MaxEnt's path distribution (Ziebart et al. 2008) with the cell's step cost softplus(-r) and a
stop allowed only at the goal. A proficiency-l demonstrator's reward is sin(pi l / 2) r, as in
the paper: l = -1 heads for its goal through what the expert avoids, l = 0 minds only the
distance. A demonstration cut before its goal (the goal message's cell, not its last) is a
prefix of such a path: P = prod_t w(s_t) G(s_T, g) / G(s_0, g).

One sparse LU of I - M per reward serves every goal: the goals are right-hand sides, solved in
blocks on every core. The gradient's expected departures need the rows of G at the drives'
starts: where the moves are symmetric (M^T = D^-1 M D, D = diag(w)) a row is a column's
multiple, and drives goal to goal start at goals, so a block (goals in chain order) solves its
goals' and its starts' columns once; else one transposed solve per goal, a forward one where
the moves are symmetric, with a second LU of the transpose where not (docs/lirl.md,
'Goal-conditioned demonstrations').
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, ClassVar
from weakref import WeakKeyDictionary

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import connected_components
from scipy.special import expit

from lirl_ros.core.config import Settings, setting
from lirl_ros.core.engine.cancel import check_cancelled
from lirl_ros.core.engine.demos import END_GOAL, DemonstrationCounts
from lirl_ros.core.engine.mdp import MDP, nested_dissection_order

__all__ = [
    "DemonstratorOptions",
    "GoalLikelihood",
    "MoveGraph",
    "chain_order",
    "demonstrator_info",
    "demonstrator_options",
    "goal_likelihood_for",
    "move_graph",
    "uses_goal_model",
]

#: Right-hand sides are e_g times this (2^800), so path sums down to about 1e-540 stay
#: representable: a long drive's G(s_0, g) underflows double precision unscaled.
RHS_SCALE = 2.0**800
#: The smallest scaled path sum taken as in range: the gradient's transposed solve divides by
#: it, and 1e-280 leaves G^T that 1 / sum 28 orders of magnitude before overflow.
_TINY = 1e-280
#: The most goals solved together (SuperLU's solves gain little past it).
GOAL_BLOCK = 64
#: Bytes one dense S x block array may take: a block in flight holds about five of them.
BLOCK_BYTES = 128 * 2**20
#: The smallest step weight the symmetric transposed solve divides by; below it (a reward
#: near float's floor) the transpose gets its own LU.
_SMALLEST_WEIGHT = 1e-200


def goal_block(n_states: int) -> int:
    """Goals per solve on n_states states: GOAL_BLOCK, fewer where its arrays would pass
    BLOCK_BYTES (a 1.7 M-cell map solves 9 at a time)."""
    return max(1, min(GOAL_BLOCK, BLOCK_BYTES // (8 * max(1, n_states))))


def balanced_block(n_goals: int, most: int) -> int:
    """Goals per solve so that `n_goals` split into a whole number of rounds of the solve
    threads, none larger than `most` (150 goals on two threads: four blocks of 38, two
    rounds, not 64, 64 and 22 in three)."""
    threads = solve_threads()
    blocks = threads * max(1, -(-n_goals // (threads * most)))
    return max(1, -(-n_goals // blocks))


def solve_threads() -> int:
    """Blocks of goals solved at once: one per core this process may run on (at most 4, past
    which the solves' memory traffic, not cores, bounds them)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(4, cores))


_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    """The process's solve threads, started on first use (a forked child starts its own)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(solve_threads(), thread_name_prefix="lirl-goals")
    return _POOL


def _forget_pool() -> None:
    global _POOL
    _POOL = None  # the parent's threads do not exist in a forked child


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


@dataclass(frozen=True)
class DemonstratorOptions(Settings):
    """Which demonstrator model scores the demonstrations (docs/lirl.md, 'Goal-conditioned
    demonstrations')."""

    OWNER: ClassVar[str] = "demonstrator option"

    demonstrator_model: str = setting(
        "auto", "auto: goal-conditioned where every demonstration carries a goal (drives on "
        "a map), else the paper's; wandering: the paper's discounted soft-optimal demonstrator; "
        "goal: goal-conditioned (every demonstration needs a goal)",
        choices=("auto", "wandering", "goal"))
    goal_discount: float = setting(
        1.0, "a goal-conditioned step's weight factor (1: undiscounted; less shortens routes)",
        low=0.0, high=1.0, open_low=True)


class MoveGraph:
    """The moves of an MDP as a path takes them: each (state, action)'s most likely successor,
    moves that stay dropped; built once per MDP with a fill-reducing order for I - M."""

    def __init__(self, mdp: MDP) -> None:
        best = np.argmax(mdp.probabilities, axis=2)
        self.successor = np.take_along_axis(mdp.successors, best[..., None], axis=2)[..., 0]
        n = mdp.n_states
        source = np.repeat(np.arange(n), mdp.n_actions)
        target = self.successor.ravel()
        moves = source != target
        adjacency = sp.csr_matrix((np.ones(int(moves.sum())), (source[moves], target[moves])),
                                  shape=(n, n))
        adjacency.sum_duplicates()
        #: Each (state, action)'s move length in cells (0 where it stays); None: unit moves.
        self.move_length: np.ndarray | None = None
        self._length_matrix: sp.csr_matrix | None = None
        lengths = mdp.step_lengths
        if lengths is not None and np.any(np.tile(lengths, n)[moves] != 1.0):
            self.move_length = np.where(self.successor != np.arange(n)[:, None],
                                        lengths[None, :], 0.0)
            summed = sp.csr_matrix((self.move_length.ravel()[moves],
                                    (source[moves], target[moves])), shape=(n, n))
            summed.sum_duplicates()  # the same pattern and order as adjacency's
            # Two actions to one cell are one move: their mean length (equal on a grid).
            self._length_matrix = sp.csr_matrix(
                (summed.data / adjacency.data, summed.indices, summed.indptr), shape=(n, n))
        adjacency.data[:] = 1.0  # two actions to one cell are one move of the path
        self.n_states = n
        self.degree = max(1, int(np.diff(adjacency.indptr).max(initial=0)))
        _, self.component = connected_components(adjacency, directed=True, connection="strong")
        #: Whether every move can be taken back (then (I - M)^T = D^-1 (I - M) D, D = diag(w)).
        self.symmetric = self._length_matrix is None and (adjacency != adjacency.T).nnz == 0
        pattern = (adjacency + sp.identity(n, format="csr")).tocsr()
        self.order = nested_dissection_order((pattern + pattern.T).tocsr())
        #: Each state's place in the permuted system (the inverse of `order`).
        self.position = np.empty(n, dtype=np.int64)
        self.position[self.order] = np.arange(n)
        permuted = pattern[self.order][:, self.order].tocsc()
        permuted.sort_indices()
        self._indptr, self._indices = permuted.indptr, permuted.indices
        columns = np.repeat(np.arange(n), np.diff(permuted.indptr))
        self._diagonal = permuted.indices == columns
        # Entry (i, j) of the permuted matrix is -w of original row order[i].
        self._row_state = self.order[permuted.indices]
        self._entry_length: np.ndarray | None = None
        if self._length_matrix is not None:  # each entry's move length (0 on the diagonal)
            off = ~self._diagonal
            self._entry_length = np.zeros(len(columns))
            self._entry_length[off] = np.asarray(self._length_matrix[
                self._row_state[off], self.order[columns[off]]]).ravel()
            # M_len in the permuted system's order, as the solves produce their columns.
            self._length_matrix = self._length_matrix[self.order][:, self.order].tocsr()
            self._length_rows = self.order[np.repeat(np.arange(n),
                                                     np.diff(self._length_matrix.indptr))]

    def stays(self, state_action: np.ndarray) -> int:
        """How many of these (state, action) counts are moves that stay in their state."""
        staying = self.successor == np.arange(self.n_states)[:, None]
        return int(round(float(np.asarray(state_action)[..., staying].sum())))

    @property
    def unit_moves(self) -> bool:
        """Whether every move is one cell long (then a step's weight is its state's alone)."""
        return self.move_length is None

    def factor(self, cost: np.ndarray, log_scale: float, transposed: bool = True) -> PathSolver:
        """Solves with I - M, M[s, s'] = exp(length(s, s') (log_scale - cost[s])): a step's log
        weight is its length times its departure cell's (as if it were that many unit moves);
        with `transposed` False, solves with I - M alone (no second LU where the moves are not
        symmetric)."""
        if self._entry_length is None:
            weight = np.exp(log_scale - cost)[self._row_state]
        else:
            weight = np.exp(self._entry_length * (log_scale - cost[self._row_state]))
        data = np.where(self._diagonal, 1.0, -weight)
        shape = (self.n_states, self.n_states)
        matrix = sp.csc_matrix((data, self._indices, self._indptr), shape=shape)
        step_weight = np.exp(log_scale - cost)[self.order]
        if self.symmetric and step_weight.min(initial=1.0) > _SMALLEST_WEIGHT:
            return PathSolver(spla.splu(matrix, permc_spec="NATURAL"), None, step_weight)
        if not transposed:
            return PathSolver(spla.splu(matrix, permc_spec="NATURAL"), None, None)
        # The transpose's CSC arrays are the matrix's read as CSR.
        transposed = sp.csr_matrix((data, self._indices, self._indptr), shape=shape).tocsc()
        return PathSolver(spla.splu(matrix, permc_spec="NATURAL"),
                          spla.splu(transposed, permc_spec="NATURAL"), None)

    def length_weighted(self, cost: np.ndarray, log_scale: float) -> sp.csr_matrix:
        """M with each entry times its move's length, in the permuted system's order (graphs
        whose moves are not all unit): (M_len G)[s, g] sums, over the first steps of paths
        from s to g, length times weight."""
        lengths = self._length_matrix
        if lengths is None:
            raise ValueError("every move of this graph is one cell long: M G = G - I")
        data = lengths.data * np.exp(lengths.data * (log_scale - cost[self._length_rows]))
        return sp.csr_matrix((data, lengths.indices, lengths.indptr), shape=lengths.shape)


class PathSolver:
    """Solves with A = I - M and with A^T, in the move graph's permuted order (the order the
    LU was factorised in, so no solve permutes its right-hand sides).

    Where the moves are symmetric, A^T = D^-1 A D (D = diag(w)), so A^-T b = D^-1 A^-1 D b:
    SuperLU's forward solve, about twice as fast as its transposed one, and no second LU.
    """

    def __init__(self, lu: spla.SuperLU, transposed: spla.SuperLU | None,
                 step_weight: np.ndarray | None) -> None:
        self._lu, self._transposed, self._weight = lu, transposed, step_weight

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """A^-1 rhs (rhs S x B, permuted order)."""
        return self._lu.solve(rhs)

    def solve_transposed(self, rhs: np.ndarray) -> np.ndarray:
        """A^-T rhs (rhs S x B, permuted order)."""
        if self._transposed is not None:
            return self._transposed.solve(rhs)
        if self._weight is None:
            raise ValueError("this solver was factored without its transpose")
        weight = self._weight[:, None]
        return self._lu.solve(weight * rhs) / weight

    @property
    def step_weight(self) -> np.ndarray | None:
        """w in the permuted order where A^T = D^-1 A D (then a row of A^-1 is a column's
        multiple: A^-T e_r = w_r D^-1 A^-1 e_r), else None."""
        return self._weight


@dataclass(frozen=True)
class _Routes:
    """One group's goal-directed demonstrations: starts, ends, goals, weights, and which are
    prefixes (cut before their goal)."""

    starts: np.ndarray
    ends: np.ndarray
    goals: np.ndarray
    weights: np.ndarray
    departures: np.ndarray  # (S,) how often each state was left
    travelled: np.ndarray  # (S,) the cells moved from each state (departures on unit moves)
    distinct: np.ndarray  # the distinct goals, in chain order (chain_order)
    column: np.ndarray  # each route's goal's index in `distinct`

    @property
    def prefix(self) -> np.ndarray:
        return self.ends != self.goals


def chain_order(starts: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """The distinct goals, each followed where it can be by the goal of a drive that starts
    there: a robot drives goal to goal, so consecutive goals in a block are mostly one drive's
    start and end, and one solve of that cell serves both (GoalLikelihood._block)."""
    following: dict[int, list[int]] = {}
    for start, goal in sorted(set(zip(starts.tolist(), goals.tolist()))):
        if start != goal:
            following.setdefault(start, []).append(goal)
    distinct = np.unique(goals).tolist()
    reached = {g for start in distinct for g in following.get(start, ())}
    heads = [g for g in distinct if g not in reached] + distinct  # then what cycles hold
    placed: dict[int, None] = {}
    for head in heads:
        here: int | None = head
        while here is not None and here not in placed:
            placed[here] = None
            here = next((g for g in following.get(here, ()) if g not in placed), None)
    return np.fromiter(placed, dtype=np.int64, count=len(placed))


class GoalLikelihood:
    """The goal-conditioned log-likelihood of each proficiency group, and its gradient in the
    group's reward; `unreachable` counts goals no path reaches from their drive's end (those
    drives head for where they end instead)."""

    def __init__(self, graph: MoveGraph, state_action: np.ndarray, routes: list[np.ndarray],
                 discount: float = 1.0, block: int | None = None) -> None:
        if not 0.0 < discount <= 1.0:
            raise ValueError(f"goal_discount must lie in (0, 1], got {discount}")
        self.graph, self.discount = graph, float(discount)
        #: Goals per solve (None: goal_block's choice for the graph's size).
        self.block = block
        self.unreachable = 0
        self.groups = [self._group(counts, rows) for counts, rows in zip(state_action, routes)]

    def _group(self, state_action: np.ndarray, rows: np.ndarray) -> _Routes:
        staying = self.graph.stays(state_action)
        if staying:
            raise ValueError(f"goal-conditioned demonstrations move every step; {staying} of "
                             "these steps stay where they are (use demonstrator_model=wandering)")
        ends = self.graph.successor[rows[:, 1], rows[:, 2]]
        goals = np.where(rows[:, 3] == END_GOAL, ends, rows[:, 3])
        component = self.graph.component
        lost = (component[goals] != component[ends]) | (component[rows[:, 0]] != component[ends])
        self.unreachable += int(rows[lost, 4].sum())
        goals = np.where(lost, ends, goals)
        state_action = np.asarray(state_action, dtype=np.float64)
        departures = state_action.sum(axis=1)
        length = self.graph.move_length
        travelled = departures if length is None else (state_action * length).sum(axis=1)
        distinct = chain_order(rows[:, 0], goals)
        by_cell = np.argsort(distinct)
        column = by_cell[np.searchsorted(distinct[by_cell], goals)]  # goal -> place in distinct
        return _Routes(rows[:, 0], ends, goals, rows[:, 4].astype(np.float64), departures,
                       travelled, distinct, column)

    def log_weights(self, reward: np.ndarray) -> np.ndarray:
        """log w(s): a unit move's log weight (its negated cost) for a reward."""
        return -self.step_cost(reward) + self.log_scale

    @staticmethod
    def step_cost(reward: np.ndarray) -> np.ndarray:
        """softplus(-r): the cost of a unit move out of each cell."""
        return np.logaddexp(0.0, -np.asarray(reward, dtype=np.float64))

    @property
    def log_scale(self) -> float:
        """log(goal_discount / d): every step's weight factor, so that path sums converge."""
        return float(np.log(self.discount / self.graph.degree))

    def __call__(self, group: int, reward: np.ndarray) -> tuple[float, np.ndarray]:
        """(log P of the group's demonstrations, d/d reward)."""
        return self._evaluate(group, reward, True)  # type: ignore[return-value]

    def value(self, group: int, reward: np.ndarray, sample: int | None = None) -> float:
        """log P of the group's demonstrations alone: the goals' solves without the gradient's
        (a judge's or a scale's score). With `sample`, an estimate from at most that many
        distinct goals, evenly spaced along the chains: the steps' term exact, the path sums'
        term of the sampled goals' routes scaled up by their share of the routes (a choice
        among a few rewards, where a full solve per goal would dominate the time)."""
        return self._evaluate(group, reward, False, sample)[0]

    def _evaluate(self, group: int, reward: np.ndarray, with_gradient: bool,
                  sample: int | None = None) -> tuple[float, np.ndarray | None]:
        routes = self.groups[group]
        if not np.all(np.isfinite(reward)):
            raise FloatingPointError("a non-finite reward has no path sums")
        cost, log_scale = self.step_cost(reward), self.log_scale
        try:
            solver = self.graph.factor(cost, log_scale, transposed=with_gradient)
        except RuntimeError as error:  # SuperLU: exactly singular (steps weighing 1 in float)
            raise FloatingPointError(f"the path sums diverge: {error}") from error
        if self.graph.unit_moves:
            value = float(routes.departures @ (-cost + log_scale))
            lengths = None
        else:
            value = float(routes.travelled @ (log_scale - cost))
            lengths = self.graph.length_weighted(cost, log_scale)
        distinct, column, share = routes.distinct, routes.column, 1.0
        if sample is not None and not with_gradient and 0 < sample < len(distinct):
            kept = np.unique(np.linspace(0, len(distinct) - 1, sample).round().astype(np.int64))
            renumber = np.full(len(distinct), -1, dtype=np.int64)
            renumber[kept] = np.arange(len(kept))
            distinct, column = distinct[kept], renumber[column]  # -1: a route left out
            share = float(routes.weights[column >= 0].sum() / routes.weights.sum())
        parts = self._goal_blocks(solver, routes, distinct, column, lengths, with_gradient)
        if not with_gradient:
            value += sum(part for part, _ in parts) / share
            if not np.isfinite(value):
                raise FloatingPointError("the path sums left float range")
            return value, None
        moved = np.zeros(self.graph.n_states)  # expected cells moved from each state
        for part, block_moved in parts:
            value += part
            moved += block_moved
        expected = moved[self.graph.position]
        gradient = (routes.travelled - expected) * expit(-np.asarray(reward, dtype=np.float64))
        if not (np.isfinite(value) and np.all(np.isfinite(gradient))):
            raise FloatingPointError("the path sums' gradient left float range")
        return value, gradient

    def _goal_blocks(self, solver: PathSolver, routes: _Routes, distinct: np.ndarray,
                     column: np.ndarray, lengths: sp.csr_matrix | None,
                     with_gradient: bool = True) -> list[tuple[float, np.ndarray | None]]:
        """Each block of goals' terms (at most two solves per goal: G e_g, G^T of its starts)."""
        size = self.block or balanced_block(len(distinct), goal_block(self.graph.n_states))
        blocks = [(first, distinct[first:first + size]) for first in range(0, len(distinct), size)]

        def solve_block(first: int, block: np.ndarray) -> tuple[float, np.ndarray]:
            pick = (column >= first) & (column < first + len(block))
            return self._block(solver, routes, block, pick, column[pick] - first, lengths,
                               with_gradient)

        def refusable(first: int, block: np.ndarray) -> tuple[float, np.ndarray] | str:
            # A refusal comes back as its message and is raised here, after every block: raised
            # inside the pool's threads, each refused evaluation left resident memory behind
            # (docs/lirl.md, "Refused steps").
            try:
                return solve_block(first, block)
            except FloatingPointError as error:
                return str(error)

        if len(blocks) <= 1:
            return [solve_block(*b) for b in blocks]
        check_cancelled()  # SuperLU's solves release the GIL; parts are summed in block order
        parts = list(_pool().map(lambda b: refusable(*b), blocks))
        check_cancelled()
        refusals = [part for part in parts if isinstance(part, str)]
        if refusals:
            raise FloatingPointError(refusals[0])
        return parts

    def _block(self, solver: PathSolver, routes: _Routes, goals: np.ndarray, pick: np.ndarray,
               column: np.ndarray, lengths: sp.csr_matrix | None = None,
               with_gradient: bool = True) -> tuple[float, np.ndarray | None]:
        """A block of goals: its routes' -log G(s_0, g) (+ log G(s_T, g) for prefixes), and
        their expected departures (times the moves' lengths: `lengths`, M_len) in the permuted
        order.

        The expected departures need G^T of the routes' starts (and prefixes' ends). Where the
        moves are symmetric and those cells are mostly the block's own goals (drives goal to
        goal), their columns of G are solved with the goals' and give the rows, so the block
        costs one solve per cell instead of two per goal; else one transposed solve per goal."""
        n, k = self.graph.n_states, len(goals)
        where = self.graph.position  # every index into a solve's rows is a state's position
        goal_rows, start_rows = where[goals], where[routes.starts[pick]]
        prefix = routes.prefix[pick]
        end_rows, weights = where[routes.ends[pick][prefix]], routes.weights[pick]
        # the cells whose rows of G the gradient needs, beyond the goals' own
        extra = np.setdiff1d(np.concatenate([start_rows, end_rows]), goal_rows)
        reuse = with_gradient and solver.step_weight is not None and len(extra) < k
        solved = np.concatenate([goal_rows, extra]) if reuse else goal_rows
        unit = np.zeros((n, len(solved)), order="F")
        unit[solved, np.arange(len(solved))] = RHS_SCALE
        columns = solver.solve(unit)  # RHS_SCALE G[:, c] for each solved cell c
        del unit
        paths = columns[:, :k]
        from_start = paths[start_rows, column]
        from_end = paths[end_rows, column[prefix]]
        if np.any(~(from_start > _TINY)) or np.any(~(from_end > _TINY)) or not np.all(
                np.isfinite(paths[goal_rows, np.arange(k)])):
            raise FloatingPointError("a goal's path sum under- or overflowed")
        value = -float(weights @ np.log(from_start)) + float(
            weights[prefix] @ np.log(from_end))
        value += (weights.sum() - weights[prefix].sum()) * np.log(RHS_SCALE)
        if not with_gradient:
            return value, None
        rows = np.concatenate([start_rows, end_rows])
        goal_of = np.concatenate([column, column[prefix]])
        back = np.concatenate([weights / from_start, -weights[prefix] / from_end])
        reverse = self._rows_from_columns(solver, columns, solved, rows, goal_of, back, k) if (
            reuse) else None
        if reverse is None:
            dense = np.zeros((n, k), order="F")
            np.add.at(dense, (rows, goal_of), back)
            reverse = solver.solve_transposed(dense)  # G^T b / RHS_SCALE
            del dense
        if lengths is None:  # M G = G - I: the departures from each state
            moved = np.einsum("ij,ij->i", reverse, paths)
            np.add.at(moved, goal_rows, -RHS_SCALE * reverse[goal_rows, np.arange(k)])
        else:
            moved = np.einsum("ij,ij->i", reverse, lengths @ paths)
        return value, moved

    @staticmethod
    def _rows_from_columns(solver: PathSolver, columns: np.ndarray, solved: np.ndarray,
                           rows: np.ndarray, goal_of: np.ndarray, back: np.ndarray, k: int,
                           ) -> np.ndarray | None:
        """G^T b / RHS_SCALE for b = sum back_i e_{rows_i} e_{goal_of_i}^T from the solved
        columns (A^-T e_r = w_r D^-1 A^-1 e_r); None where a coefficient leaves float range
        (then the caller solves the transpose)."""
        weight = solver.step_weight
        slot = np.empty(int(solved.max()) + 1, dtype=np.int64)
        slot[solved] = np.arange(len(solved))
        coefficient = back * weight[rows]  # D b (b already carries 1 / RHS_SCALE)
        if not np.all(np.isfinite(coefficient)) or np.any((coefficient == 0.0) & (back != 0.0)):
            return None
        combine = sp.csr_matrix((coefficient, (slot[rows], goal_of)), shape=(len(solved), k))
        # the columns carry RHS_SCALE: divided out after the sum, where it cannot underflow
        reverse = np.asarray(combine.T @ columns.T).T
        reverse /= RHS_SCALE * weight[:, None]  # in place: a block holds few S x k arrays
        return reverse if np.all(np.isfinite(reverse)) else None


_GRAPHS: WeakKeyDictionary[MDP, MoveGraph] = WeakKeyDictionary()


def move_graph(mdp: MDP) -> MoveGraph:
    """The MDP's MoveGraph, built once per MDP (its ordering is the costly part)."""
    graph = _GRAPHS.get(mdp)
    if graph is None:
        graph = _GRAPHS[mdp] = MoveGraph(mdp)
    return graph


def uses_goal_model(counts: DemonstrationCounts, options: DemonstratorOptions) -> bool:
    """Whether the options score these counts with the goal-conditioned model (auto: where
    every demonstration carries a goal); ValueError where goal is asked of counts without."""
    model = options.demonstrator_model
    if model == "wandering" or (model == "auto" and not counts.goal_directed):
        return False
    if model == "goal" and not counts.goal_directed:
        raise ValueError("demonstrator_model=goal needs a goal on every demonstration (drives "
                         "on a map carry one)")
    return True


def goal_likelihood_for(mdp: MDP, counts: DemonstrationCounts, options: DemonstratorOptions,
                        groups: np.ndarray | None = None, merge: bool = False,
                        ) -> GoalLikelihood | None:
    """The goal-conditioned likelihood of counts' groups (those `groups` selects, a boolean
    mask; merge: all of them as one group, as a positive-only baseline learns) when the
    options choose it (auto: every demonstration carries a goal), else None (the paper's)."""
    if not uses_goal_model(counts, options):
        return None
    chosen = np.ones(len(counts.proficiencies), bool) if groups is None else np.asarray(groups)
    routes = [rows for rows, keep in zip(counts.routes, chosen) if keep]
    state_action = counts.state_action[chosen]
    if merge:
        routes, state_action = [np.concatenate(routes)], state_action.sum(axis=0)[None]
    return GoalLikelihood(move_graph(mdp), state_action, routes, options.goal_discount)


def demonstrator_info(goals: GoalLikelihood | None) -> dict[str, object]:
    """A fit's info on a goal-conditioned model (goals no path reached); none for the paper's."""
    if goals is None:
        return {}
    return {"demonstrator_model": "goal", "goals_unreachable": goals.unreachable}


def demonstrator_options(options: Mapping[str, Any]) -> DemonstratorOptions:
    """The demonstrator options among a fit's flat options (the defaults for those not there)."""
    names = {f.name for f in dataclasses.fields(DemonstratorOptions)}
    return DemonstratorOptions(**{k: v for k, v in options.items() if k in names})
