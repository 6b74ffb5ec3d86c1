"""The likelihood of a block-diagonal MDP evaluated block by block, wherever the blocks live.

A union of worlds (core.worlds.union) is one MDP whose transitions never leave a world, so each
group's soft-Bellman (or goal-conditioned) log-likelihood is the sum of the blocks' and its
gradient in the reward is theirs side by side. That makes the likelihood the part of a joint fit
that spreads over machines: each block's term (its MDP, its share of the counts, its solvers'
warm values and LU factors) can live where it is evaluated, while the reward model (LIRL's GP,
MaxEnt's weights) stays with the caller, who only sends each block its slice of the rewards and
gets back the block's values and its slice of the gradient.

``SplitLikelihood`` is that arrangement for one MDP: its blocks, their offsets and a
``BlockRunner`` that keeps the blocks' states and evaluates them (``LocalBlocks`` here, in
process; runs.cluster's on a Dask cluster). A fit finds it through ``split_for(mdp)`` while a
``splitting(split)`` block is active, so the registry's fits run unchanged (LIRLObjective and
MaxEnt ask). Everything a block needs to be rebuilt is in its ``BlockSpec``, which the caller
keeps: a runner that loses a block rebuilds it from there. The caller also keeps each group's
soft values (its solvers' ``v``) and sends them as the warm start of every request, so a block
rebuilt elsewhere starts where the lost one would have.
"""

from __future__ import annotations

import contextvars
import hashlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lirl_ros.core.engine.demos import END_GOAL
from lirl_ros.core.engine.goals import (
    GoalLikelihood,
    MoveGraph,
)
from lirl_ros.core.engine.likelihood import pseudo_start, soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP, SoftSolution, WarmSoftSolver

__all__ = [
    "BlockInfo",
    "BlockRequest",
    "BlockResult",
    "BlockRunner",
    "BlockSpec",
    "BlockTerms",
    "LocalBlocks",
    "SplitLikelihood",
    "SplitTerms",
    "split_for",
    "splitting",
]


@dataclass(frozen=True)
class BlockSpec:
    """What one block's terms are built from (picklable, no solver state): its own MDP, the
    groups' (state, action) counts on its states and, for the goal-conditioned model, each
    group's routes in its states (None: the paper's wandering model)."""

    mdp: MDP
    state_action: np.ndarray  # (groups, S_block, A)
    routes: tuple[np.ndarray, ...] | None
    goal_discount: float = 1.0

    @property
    def nbytes(self) -> int:
        routes = 0 if self.routes is None else sum(r.nbytes for r in self.routes)
        return int(self.mdp.successors.nbytes + self.mdp.probabilities.nbytes
                   + self.state_action.nbytes + routes)


@dataclass(frozen=True)
class BlockInfo:
    """What the caller needs of a block once it is built: its move graph's degree (the goal
    model scales every step by the union's, the largest) and its goals no path reaches."""

    degree: int
    unreachable: int


@dataclass(frozen=True)
class BlockRequest:
    """One evaluation of a block: its rows of every group's reward (S_block, groups), which
    groups share a solve, each group's solver tolerance and warm start (None: cold), and the
    degree the goal model divides by."""

    rewards: np.ndarray
    shared: list[float] | None
    tols: tuple[float, ...]
    warm: tuple[np.ndarray | None, ...]
    degree: int


@dataclass(frozen=True)
class BlockResult:
    """A block's log-likelihood per group, d/d reward on its rows (S_block, groups), and the
    soft values it ended at per group (None for a group it does not hold or the goal model)."""

    values: np.ndarray
    gradients: np.ndarray
    soft_values: tuple[np.ndarray | None, ...]


class BlockTerms:
    """One block's likelihood terms with their state kept between evaluations where the block
    lives: a warm soft solver per group (its LU factor a preconditioner for the next solve)
    or the goal model's move graph (its fill-reducing order, built once). Only the spec is
    pickled: a copy moved to another process rebuilds its state there."""

    def __init__(self, spec: BlockSpec) -> None:
        self.spec = spec
        mdp = spec.mdp
        # Groups without a demonstration in this block add nothing here: no solve for them.
        self.groups = [i for i in range(len(spec.state_action)) if spec.state_action[i].any()]
        self.solvers = {i: WarmSoftSolver(mdp) for i in self.groups}
        self.starts = {i: pseudo_start(mdp, spec.state_action[i]) for i in self.groups}
        self.goals: GoalLikelihood | None = None
        if spec.routes is not None:
            # A graph of its own (not goals.move_graph's shared one): its degree is set to the
            # union's for every request.
            graph = MoveGraph(mdp)
            self.goals = GoalLikelihood(graph, spec.state_action[self.groups],
                                        [spec.routes[i] for i in self.groups],
                                        spec.goal_discount)

    def __reduce__(self) -> tuple[type, tuple[BlockSpec]]:
        return BlockTerms, (self.spec,)

    def __sizeof__(self) -> int:
        # What moving it would cost: its spec and the state it rebuilds (a scheduler weighing
        # where to evaluate a block keeps it where it is).
        return 2 * self.spec.nbytes

    @property
    def info(self) -> BlockInfo:
        if self.goals is None:
            return BlockInfo(1, 0)
        return BlockInfo(int(self.goals.graph.degree), int(self.goals.unreachable))

    def evaluate(self, request: BlockRequest) -> BlockResult:
        """The block's share of every group's likelihood at the request's rewards."""
        rewards = np.asarray(request.rewards, dtype=np.float64)
        n_groups = rewards.shape[1]
        values = np.zeros(n_groups)
        gradients = np.zeros_like(rewards)
        soft: list[np.ndarray | None] = [None] * n_groups
        if self.goals is not None:
            self.goals.graph.degree = request.degree
            for j, i in enumerate(self.groups):
                values[i], gradients[:, i] = self.goals(j, rewards[:, i])
            return BlockResult(values, gradients, tuple(soft))
        solved: dict[float, tuple[int, SoftSolution]] = {}  # as LIRLObjective._likelihood
        for i in self.groups:
            solver = self.solvers[i]
            solver.tol, solver.v = request.tols[i], request.warm[i]
            key = i if request.shared is None else request.shared[i]
            first = solved.get(key)
            if first is not None:
                solver.adopt(self.solvers[first[0]])
            lik = soft_log_likelihood(self.spec.mdp, rewards[:, i], self.spec.state_action[i],
                                      solver=solver, start=self.starts[i],
                                      solution=None if first is None else first[1])
            if first is None:
                solved[key] = (i, lik.solution)
            values[i], gradients[:, i], soft[i] = lik.value, lik.gradient, solver.v
        return BlockResult(values, gradients, tuple(soft))


class BlockRunner(Protocol):
    """Where blocks live and are evaluated: ``build`` places the blocks of one set of terms
    (named by `key`), ``evaluate`` runs one request per block and returns their results in the
    blocks' order, ``release`` forgets them."""

    def build(self, key: str, specs: Sequence[BlockSpec]) -> list[BlockInfo]: ...

    def evaluate(self, key: str, requests: Sequence[BlockRequest]) -> list[BlockResult]: ...

    def release(self, key: str) -> None: ...


class LocalBlocks:
    """Every block in this process, evaluated one after another: the reference the cluster's
    runner is checked against, and a runner for tests."""

    def __init__(self) -> None:
        self.blocks: dict[str, list[BlockTerms]] = {}

    def build(self, key: str, specs: Sequence[BlockSpec]) -> list[BlockInfo]:
        self.blocks[key] = [BlockTerms(spec) for spec in specs]
        return [block.info for block in self.blocks[key]]

    def evaluate(self, key: str, requests: Sequence[BlockRequest]) -> list[BlockResult]:
        return [block.evaluate(r) for block, r in zip(self.blocks[key], requests, strict=True)]

    def release(self, key: str) -> None:
        self.blocks.pop(key, None)


class SplitTerms:
    """Every group's log-likelihood on the split MDP and its gradient, summed over the blocks
    (one request per block per evaluation); ``unreachable`` counts the goal model's goals no
    path reaches, as GoalLikelihood's does."""

    def __init__(self, split: SplitLikelihood, key: str, infos: list[BlockInfo],
                 goal: bool) -> None:
        self.split, self.key, self.goal = split, key, goal
        self.degree = max(info.degree for info in infos)
        self.unreachable = sum(info.unreachable for info in infos)

    def __call__(self, rewards: np.ndarray, shared: list[float] | None,
                 solvers: Sequence[WarmSoftSolver]) -> tuple[float, np.ndarray]:
        """(sum of the groups' log-likelihoods, d/d reward (S, groups)) at rewards (S, groups).
        Each solver gives its group's tolerance and warm values and takes the values the blocks
        ended at (the caller's copy of the blocks' state)."""
        if self.split.closed(self.key):
            raise RuntimeError("these likelihood terms' split was closed: evaluate them inside "
                               "its splitting() block")
        rewards = np.asarray(rewards, dtype=np.float64)
        slices = self.split.slices
        tols = tuple(float(s.tol) for s in solvers)
        requests = [
            BlockRequest(np.ascontiguousarray(rewards[rows]), shared, tols,
                         tuple(None if s.v is None else np.ascontiguousarray(s.v[rows])
                               for s in solvers), self.degree)
            for rows in slices]
        results = self.split.runner.evaluate(self.key, requests)
        gradients = np.concatenate([r.gradients for r in results])
        value = float(sum(float(np.sum(r.values)) for r in results))
        if not self.goal:
            for i, solver in enumerate(solvers):
                v = np.zeros(len(rewards)) if solver.v is None else solver.v.copy()
                for rows, result in zip(slices, results):
                    if result.soft_values[i] is not None:
                        v[rows] = result.soft_values[i]
                solver.v = v
        return value, gradients


class SplitLikelihood:
    """`mdp` (the whole, e.g. a union's) as the blocks `blocks` at `offsets` (n + 1 state
    offsets), evaluated by `runner`. ``terms`` gives the likelihood terms of some counts,
    built once per distinct counts (a fit's objective rebuilt on the same demonstrations, as
    LIRL's re-pivoting does, finds its blocks warm)."""

    def __init__(self, mdp: MDP, blocks: Sequence[MDP], offsets: Sequence[int],
                 runner: BlockRunner) -> None:
        offsets = [int(o) for o in offsets]
        if len(offsets) != len(blocks) + 1 or offsets[0] != 0 or offsets[-1] != mdp.n_states:
            raise ValueError(f"{len(blocks)} blocks need {len(blocks) + 1} offsets from 0 to "
                             f"{mdp.n_states}, got {offsets}")
        for k, block in enumerate(blocks):
            if block.n_states != offsets[k + 1] - offsets[k]:
                raise ValueError(f"block {k} has {block.n_states} states, its offsets "
                                 f"{offsets[k + 1] - offsets[k]}")
        self.mdp, self.blocks, self.offsets, self.runner = mdp, list(blocks), offsets, runner
        self.slices = [slice(offsets[k], offsets[k + 1]) for k in range(len(blocks))]
        self._terms: dict[str, SplitTerms] = {}
        #: Sets of terms built (kept after close): 0 when no fit asked for the split.
        self.built = 0

    def terms(self, state_action: np.ndarray, routes: Sequence[np.ndarray] | None,
              goal_discount: float = 1.0) -> SplitTerms:
        """The terms of these groups' counts (groups, S, A) and, for the goal model, their
        routes (per group, (n, 5) rows of counts.routes in the whole MDP's states)."""
        state_action = np.asarray(state_action, dtype=np.float64)
        digest = hashlib.sha256(state_action.tobytes())
        digest.update(repr((state_action.shape, routes is None, float(goal_discount))).encode())
        for rows in routes or ():
            digest.update(np.ascontiguousarray(rows, dtype=np.int64).tobytes())
            digest.update(b"|")
        key = f"{id(self):x}-{digest.hexdigest()[:16]}"
        if key not in self._terms:
            specs = [BlockSpec(block, np.ascontiguousarray(state_action[:, rows]),
                               None if routes is None else tuple(
                                   _block_routes(r, rows) for r in routes), goal_discount)
                     for block, rows in zip(self.blocks, self.slices)]
            infos = self.runner.build(key, specs)
            self._terms[key] = SplitTerms(self, key, infos, routes is not None)
            self.built += 1
        return self._terms[key]

    def closed(self, key: str) -> bool:
        """Whether the terms named `key` were released (close)."""
        return key not in self._terms

    def close(self) -> None:
        """Release every block the runner holds for these terms."""
        for key in self._terms:
            self.runner.release(key)
        self._terms.clear()


def _block_routes(rows: np.ndarray, states: slice) -> np.ndarray:
    """The routes (start, last, action, goal, n) starting in a block, in its own states (a
    route never leaves its block: no transition does)."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, 5)
    mine = rows[(rows[:, 0] >= states.start) & (rows[:, 0] < states.stop)].copy()
    mine[:, :2] -= states.start
    moved = mine[:, 3] != END_GOAL
    mine[moved, 3] -= states.start
    return mine


_ACTIVE: contextvars.ContextVar[SplitLikelihood | None] = contextvars.ContextVar(
    "lirl_split_likelihood", default=None)


@contextmanager
def splitting(split: SplitLikelihood) -> Iterator[SplitLikelihood]:
    """Within the block, fits on split.mdp evaluate their likelihood block by block."""
    token = _ACTIVE.set(split)
    try:
        yield split
    finally:
        _ACTIVE.reset(token)


def split_for(mdp: MDP) -> SplitLikelihood | None:
    """The active split of exactly this MDP (the object), else None: the whole is solved."""
    split = _ACTIVE.get()
    return split if split is not None and split.mdp is mdp else None
