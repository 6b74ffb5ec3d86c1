"""Held-out drives judge a learned cost map where no true reward exists.

A share of the drives is kept out of learning (the learner's ``holdout``); on the cost map the
others taught, a planner (core.engine.routes, the cost map's 0..99 scale as `lirl export` writes
it) routes between each held-out drive's start and end, and the route is compared with what the
robot drove: the share of the drive's cells within one cell of the planned route, the planned
route's length over the drive's taut length (the shortest 8-connected way through the drive's
own cells, so a 4-connected staircase is not counted as a detour), and the held-out negative
log-likelihood per step under the demonstrator model the fit used. Route figures are over the
drives of positive proficiency (a planner stands in for a good driver); the likelihood is over
all of them, each under its proficiency's reward. Where a hidden truth exists (map_sim, the
benches) the regret ratio too: the planned route's price under the hidden cost over the hidden
optimum's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components

from lirl_ros.core.engine.demos import Demonstration, DemonstrationCounts, proficiency_reward_scale
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for
from lirl_ros.core.engine.likelihood import soft_log_likelihood
from lirl_ros.core.engine.routes import RouteGraph, planner_cost
from lirl_ros.core.worlds.mapio import cost_from_reward

__all__ = ["HeldOutDrive", "HoldoutReport", "judge_held_out", "random_pairs", "route_regret",
           "routes_on"]

#: How near a planned route a drive's cell counts as on it (Chebyshev cells).
AGREEMENT_CELLS = 1
#: A free cell off the drive in the taut-length search: far dearer than any way along it.
OFF_DRIVE_COST = 1e6


@dataclass(frozen=True)
class HeldOutDrive:
    """A held-out piece of a drive: its cells start to end, as a demonstration, and its
    proficiency."""

    demonstration: Demonstration
    cells: np.ndarray

    @classmethod
    def of(cls, states: np.ndarray, actions: np.ndarray, end: int, proficiency: float,
           goal: int | None) -> HeldOutDrive:
        demo = Demonstration(states, actions, proficiency, goal=goal)
        return cls(demo, np.append(demo.states, int(end)))


@dataclass(frozen=True)
class HoldoutReport:
    """How the cost map's routes agree with the held-out drives (means over the route-judged
    drives; NaN where there were none)."""

    drives: int  # held-out pieces judged for routes (positive proficiency)
    held_out: int  # every held-out piece
    agreement: float
    length_ratio: float
    nll_per_step: float
    regret: float | None = None
    planned: list[np.ndarray] = field(default_factory=list, repr=False)
    judged: list[np.ndarray] = field(default_factory=list, repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The figures for summary.json."""
        out = {"held_out": self.held_out, "route_judged": self.drives,
               "agreement": self.agreement, "length_ratio": self.length_ratio,
               "nll_per_step": self.nll_per_step}
        if self.regret is not None:
            out["regret_ratio"] = self.regret
        return out

    def summary(self) -> str:
        if self.drives == 0 and not np.isfinite(self.agreement):
            return (f"held out {self.held_out} demonstrations: held-out NLL "
                    f"{self.nll_per_step:.4f} per step")
        line = (f"held out {self.held_out} drive pieces: {self.agreement:.0%} of the drives' "
                f"cells within {AGREEMENT_CELLS} cell of the planned route, planned/driven "
                f"length {self.length_ratio:.3f}, held-out NLL {self.nll_per_step:.4f} per step "
                f"({self.drives} route-judged)")
        if self.regret is not None:
            line += f", regret ratio under the hidden cost {self.regret:.3f}"
        return line


def routes_on(world: Any, reward: np.ndarray, free_reward: float | None = None) -> RouteGraph:
    """The planner's graph on a reward's cost map (the 0..99 scale `lirl export` writes, free
    space from `free_reward`: a fit's FitResult.free_reward; None, the best reward)."""
    g = world.geometry
    cost = cost_from_reward(reward, world.blocked, free_reward)
    return RouteGraph(g.width, g.height, planner_cost(cost, world.blocked))


def random_pairs(world: Any, count: int, rng: np.random.Generator, hidden: RouteGraph,
                 min_distance: float = 2.0) -> list[tuple[int, int]]:
    """`count` start/goal pairs of free cells at least min_distance metres apart that the
    hidden cost's graph connects (a bench's or a session's new errands)."""
    free = np.flatnonzero(~world.blocked)
    # connected: in one component of the (symmetric) graph, not a Dijkstra per candidate
    _, component = connected_components(hidden.graph, directed=False)
    pairs: list[tuple[int, int]] = []
    for _ in range(1000 * count):
        if len(pairs) == count:
            break
        a, b = (int(v) for v in rng.choice(free, 2))
        ends = world.geometry.cell_centres([a, b])
        if np.linalg.norm(ends[1] - ends[0]) >= min_distance and component[a] == component[b]:
            pairs.append((a, b))
    return pairs


def route_regret(world: Any, reward: np.ndarray, hidden: RouteGraph,
                 pairs: list[tuple[int, int]], free_reward: float | None = None,
                 ) -> tuple[float, list[np.ndarray]]:
    """The regret ratio of routes planned on a reward's cost map (their mean price under the
    hidden cost over the hidden optimum's; 1 is optimal), and the routes."""
    return _regret(hidden, routes_on(world, reward, free_reward).routes(pairs), pairs)


def _regret(hidden: RouteGraph, planned: list[np.ndarray | None],
            pairs: list[tuple[int, int]]) -> tuple[float, list[np.ndarray]]:
    """route_regret of routes already planned between `pairs`."""
    optimal = hidden.routes(pairs)
    kept = [(p, o) for p, o in zip(planned, optimal) if p is not None and o is not None]
    ratio = float(np.mean([hidden.price(p) / max(hidden.price(o), 1e-12) for p, o in kept]))
    return ratio, [p for p, _ in kept]


def judge_held_out(world: Any, reward: np.ndarray, held: list[HeldOutDrive], *,
                   demonstrator: DemonstratorOptions | None = None,
                   truth: np.ndarray | None = None,
                   free_reward: float | None = None) -> HoldoutReport:
    """The held-out report of a learned reward (see the module docstring), its routes planned
    on its cost map (free space from `free_reward`); a world without a map (an objectworld)
    is judged by the likelihood alone."""
    if not held:
        raise ValueError("no held-out drives to judge")
    nll = held_out_nll(world, reward, held, demonstrator)
    if world.blocked is None:
        return HoldoutReport(0, len(held), float("nan"), float("nan"), nll)
    g = world.geometry
    good = [h for h in held if h.demonstration.proficiency > 0 and len(h.cells) > 1]
    pairs = [(int(h.cells[0]), int(h.cells[-1])) for h in good]
    planned = routes_on(world, reward, free_reward).routes(pairs)
    kept = [(h, p) for h, p in zip(good, planned) if p is not None]
    agreement = [_near_share(h.cells, p, g.width, g.height) for h, p in kept]
    ratio = [_length(p, g.width) / max(_taut_length(h.cells, world), 1e-12) for h, p in kept]
    regret = None
    if truth is not None and kept:  # the routes just planned, priced under the truth
        ends = [(int(h.cells[0]), int(h.cells[-1])) for h, _ in kept]
        regret = _regret(routes_on(world, truth), [p for _, p in kept], ends)[0]
    return HoldoutReport(len(kept), len(held), _mean(agreement), _mean(ratio), nll, regret,
                         [p for _, p in kept], [h.cells for h, _ in kept])


def held_out_nll(world: Any, reward: np.ndarray, held: list[HeldOutDrive],
                 demonstrator: DemonstratorOptions | None = None) -> float:
    """Negative log-likelihood per step of the held-out pieces, each group under
    sin(pi l / 2) reward, with the demonstrator model a fit with these options uses."""
    mdp = world.mdp
    counts = DemonstrationCounts.from_demonstrations(
        [h.demonstration for h in held], mdp.n_states, mdp.n_actions, mdp.discount)
    options = demonstrator if demonstrator is not None else DemonstratorOptions()
    goals = goal_likelihood_for(mdp, counts, options)
    total = 0.0
    for i, level in enumerate(counts.proficiencies):
        group_reward = proficiency_reward_scale(level) * np.asarray(reward, dtype=np.float64)
        if goals is not None:
            total += goals.value(i, group_reward)
        else:
            total += soft_log_likelihood(mdp, group_reward, counts.state_action[i]).value
    steps = float(counts.state_action.sum())
    return -total / steps if steps else float("nan")


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def _near_share(cells: np.ndarray, route: np.ndarray, width: int, height: int) -> float:
    """The share of `cells` within AGREEMENT_CELLS (Chebyshev) of a cell of `route` (the
    route's neighbourhood alone, not a mask of the whole map per drive)."""
    steps = np.arange(-AGREEMENT_CELLS, AGREEMENT_CELLS + 1)
    x = (route % width)[:, None, None] + steps[None, None, :]
    y = (route // width)[:, None, None] + steps[None, :, None]
    x, y = np.broadcast_arrays(x, y)
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    return float(np.mean(np.isin(cells, (y * width + x)[inside])))


def _length(cells: np.ndarray, width: int) -> float:
    """A route's length in cells (diagonal steps sqrt 2)."""
    x, y = cells % width, cells // width
    return float(np.hypot(np.diff(x), np.diff(y)).sum())


def _taut_length(cells: np.ndarray, world: Any) -> float:
    """The shortest 8-connected way from the first to the last cell through these cells (other
    free cells only price a step off the drive out and let a diagonal pass their corner), on
    the drive's bounding box and a cell around it, not a graph of the whole map per drive."""
    g = world.geometry
    x, y = cells % g.width, cells // g.width
    x0, y0 = max(int(x.min()) - 1, 0), max(int(y.min()) - 1, 0)
    x1, y1 = min(int(x.max()) + 2, g.width), min(int(y.max()) + 2, g.height)
    width = x1 - x0
    blocked = np.asarray(world.blocked, bool).reshape(g.height, g.width)[y0:y1, x0:x1]
    cost = np.where(blocked, np.inf, OFF_DRIVE_COST).ravel()
    local = (y - y0) * width + (x - x0)
    cost[local] = 1.0
    (route,) = RouteGraph(width, y1 - y0, cost).routes([(int(local[0]), int(local[-1]))])
    return _length(route if route is not None else local, width)
