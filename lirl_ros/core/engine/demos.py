"""Demonstrations with proficiency, the proficiency-l sampler, and aggregation into counts.

A demonstrator of proficiency l in [-1, 1] follows the soft policy of sin(pi l / 2) * r, so l = 1 is
the expert, l = -1 optimises the inverted reward and l = 0 acts uniformly at random (the
leveraged-GP demonstrator model of the LIRL paper). Every algorithm sees demonstrations only
through per-proficiency aggregates, so the cost of a fit does not grow with their number.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from lirl_ros.core.engine.mdp import MDP

__all__ = [
    "Demonstration",
    "DemonstrationCounts",
    "demonstrator_policy",
    "sample_demonstrations",
    "proficiency_reward_scale",
    "validate_demonstration",
    "pack_demonstrations",
    "unpack_demonstrations",
    "DemonstratorId",
    "END_GOAL",
    "NO_GOAL_CODE",
    "ROUTE_SEGMENT_STEPS",
]

#: Proficiencies closer than this are one group (one soft-Bellman solve per group).
PROFICIENCY_RESOLUTION = 1e-6
#: Who gave a demonstration: an int (DEMOS.npz) or a str (the messages' demonstrator_id).
DemonstratorId = int | str
#: A demonstration's goal when it heads for where it ends: the successor of its last move (a
#: drive stops where it was going). None: no goal, the paper's wandering demonstrator.
END_GOAL = -1
#: DEMOS.npz's goal for a demonstration without one.
NO_GOAL_CODE = -2
#: A goal-directed demonstration scores as a chain of errands of at most this many steps, each
#: heading for where the next begins (the last for its goal): the path sums of a drive across a
#: 5 cm map would leave float range in one piece (docs/lirl.md, "Goal-conditioned
#: demonstrations"). A sub-path of a best route is a best route, so little is lost (64 steps:
#: docs/results/routes, 'A learned level and refused steps').
ROUTE_SEGMENT_STEPS = 256


@dataclass(frozen=True)
class Demonstration:
    """A trajectory of states and the actions taken in them, with its demonstrator's proficiency
    (NaN: unlabelled, made by ``Demonstration.unlabelled``), optional demonstrator id and goal
    (a state, END_GOAL for where it ends, None for none: core.engine.goals)."""

    states: np.ndarray
    actions: np.ndarray
    proficiency: float = 1.0
    demonstrator: DemonstratorId | None = None
    goal: int | None = None

    def __post_init__(self) -> None:
        states = np.asarray(self.states, dtype=np.int64).ravel()
        actions = np.asarray(self.actions, dtype=np.int64).ravel()
        if states.shape != actions.shape:
            raise ValueError(
                f"states ({len(states)}) and actions ({len(actions)}) differ in length"
            )
        if not np.isfinite(self.proficiency) or not -1.0 <= self.proficiency <= 1.0:
            raise ValueError(
                f"proficiency must be a finite number in [-1, 1], got {self.proficiency}"
            )
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "actions", actions)
        object.__setattr__(self, "proficiency", float(self.proficiency))
        if isinstance(self.demonstrator, np.integer):
            object.__setattr__(self, "demonstrator", int(self.demonstrator))
        if self.goal is not None:
            if int(self.goal) != self.goal or self.goal < END_GOAL:
                raise ValueError(f"goal must be a state index or END_GOAL, got {self.goal}")
            object.__setattr__(self, "goal", int(self.goal))

    @classmethod
    def unlabelled(
        cls, states: np.ndarray, actions: np.ndarray, demonstrator: DemonstratorId | None = None,
        goal: int | None = None,
    ) -> Demonstration:
        """A demonstration of unknown proficiency (NaN): only LIRL's estimate_proficiency uses it."""
        demo = cls(states, actions, 0.0, demonstrator, goal)
        object.__setattr__(demo, "proficiency", math.nan)
        return demo

    @property
    def labelled(self) -> bool:
        return not math.isnan(self.proficiency)

    def __len__(self) -> int:
        return len(self.states)


def validate_demonstration(demo: Demonstration, n_states: int, n_actions: int) -> str | None:
    """Why a demonstration does not fit an MDP of this size, or None if it does."""
    if len(demo) == 0:
        return "empty demonstration"
    if demo.states.min() < 0 or demo.states.max() >= n_states:
        return f"state index out of range [0, {n_states})"
    if demo.actions.min() < 0 or demo.actions.max() >= n_actions:
        return f"action index out of range [0, {n_actions})"
    if demo.goal is not None and demo.goal >= n_states:
        return f"goal index out of range [0, {n_states})"
    return None


def proficiency_reward_scale(proficiency: float | np.ndarray) -> float | np.ndarray:
    """sin(pi l / 2): the factor a proficiency-l demonstrator applies to the expert's reward."""
    return np.sin(0.5 * np.pi * np.asarray(proficiency, dtype=np.float64))


def demonstrator_policy(
    mdp: MDP, reward: np.ndarray, proficiency: float = 1.0, tol: float = 1e-8
) -> np.ndarray:
    """The soft (MaxEnt) policy a proficiency-l demonstrator follows: that of sin(pi l/2) r."""
    return mdp.solve_soft(proficiency_reward_scale(proficiency) * reward, tol=tol).policy


def sample_demonstrations(
    mdp: MDP,
    reward: np.ndarray,
    count: int,
    length: int = 8,
    proficiency: float = 1.0,
    rng: np.random.Generator | int | None = None,
    start: np.ndarray | None = None,
    tol: float = 1e-8,
    policy: np.ndarray | None = None,
) -> list[Demonstration]:
    """Sample `count` demonstrations of a proficiency-l demonstrator, all in one vectorised pass.

    Start states are uniform (or drawn from `start`); actions follow the soft policy of
    sin(pi l / 2) * reward; successors follow the MDP's transitions. A caller sampling block
    after block passes that policy (``demonstrator_policy``) instead of re-solving it each time.
    """
    rng = np.random.default_rng(rng)
    if count <= 0:
        return []
    if policy is None:
        policy = demonstrator_policy(mdp, reward, proficiency, tol)
    cumulative_policy = np.cumsum(policy, axis=1)
    states = np.empty((count, length), dtype=np.int64)
    actions = np.empty((count, length), dtype=np.int64)
    if start is None:
        current = rng.integers(0, mdp.n_states, size=count)
    else:
        current = rng.choice(mdp.n_states, size=count, p=start)
    for t in range(length):
        draws = rng.random(count)[:, None] * cumulative_policy[current, -1:]
        chosen = np.minimum((draws >= cumulative_policy[current]).sum(axis=1), mdp.n_actions - 1)
        states[:, t], actions[:, t] = current, chosen
        current = mdp.sample_successors(current, chosen, rng)
    return [Demonstration(states[i], actions[i], proficiency) for i in range(count)]


class DemonstrationCounts:
    """Per-proficiency aggregates of demonstrations: everything the algorithms need.

    For each proficiency level: (state, action) counts, discounted state visits
    sum_t gamma^t [s_t = s] (for feature expectations) and start-state counts. Adding a
    demonstration costs O(length); memory is O(levels x S x A) whatever the number of demos.
    Unlabelled demonstrations (NaN) are one group. Once a demonstration carries a demonstrator
    id, per-demonstrator groups are kept beside the label groups (``by_demonstrator``). Goal-
    directed demonstrations also count per (start, last state, last action, goal): ``routes``.
    """

    def __init__(self, n_states: int, n_actions: int, discount: float) -> None:
        self.n_states = n_states
        self.n_actions = n_actions
        self.discount = discount
        self._levels: list[float] = []
        self._state_action: list[np.ndarray] = []
        self._discounted: list[np.ndarray] = []
        self._starts: list[np.ndarray] = []
        self._n_demos: list[int] = []
        self._keys: list[DemonstratorId | None] = []  # a group's demonstrator, None by label
        self._label_sums: list[tuple[float, int]] = []  # labelled sum and count per group
        self._routes: list[dict[tuple[int, int, int, int], int]] = []  # goal-directed, per group
        self._goal_demos: list[int] = []  # demonstrations with a goal, per group
        self._by_demonstrator: DemonstrationCounts | None = None

    @classmethod
    def from_demonstrations(
        cls, demos: Iterable[Demonstration], n_states: int, n_actions: int, discount: float
    ) -> DemonstrationCounts:
        counts = cls(n_states, n_actions, discount)
        for demo in demos:
            counts.add(demo)
        return counts

    def _new_group(self, level: float, key: DemonstratorId | None = None) -> int:
        self._levels.append(float(level))
        self._state_action.append(np.zeros((self.n_states, self.n_actions)))
        self._discounted.append(np.zeros(self.n_states))
        self._starts.append(np.zeros(self.n_states))
        self._n_demos.append(0)
        self._keys.append(key)
        self._label_sums.append((0.0, 0))
        self._routes.append({})
        self._goal_demos.append(0)
        return len(self._levels) - 1

    def _level_index(self, proficiency: float) -> int:
        for i, level in enumerate(self._levels):
            if self._keys[i] is not None:
                continue
            if abs(level - proficiency) < PROFICIENCY_RESOLUTION or (
                math.isnan(level) and math.isnan(proficiency)
            ):
                return i
        return self._new_group(proficiency)

    def _fold(self, i: int, demo: Demonstration) -> None:
        np.add.at(self._state_action[i], (demo.states, demo.actions), 1.0)
        np.add.at(self._discounted[i], demo.states, self.discount ** np.arange(len(demo)))
        self._starts[i][demo.states[0]] += 1.0
        self._n_demos[i] += 1
        if demo.goal is not None:
            self._goal_demos[i] += 1
            for first in range(0, len(demo), ROUTE_SEGMENT_STEPS):
                last = min(first + ROUTE_SEGMENT_STEPS, len(demo)) - 1
                goal = demo.goal if last == len(demo) - 1 else END_GOAL
                key = (int(demo.states[first]), int(demo.states[last]), int(demo.actions[last]),
                       goal)
                self._routes[i][key] = self._routes[i].get(key, 0) + 1

    def _fold_by_demonstrator(self, demo: Demonstration) -> None:
        """Into its demonstrator's group (its label's group when it has no id)."""
        if demo.demonstrator is None:
            i = self._level_index(demo.proficiency)
        elif demo.demonstrator in self._keys:
            i = self._keys.index(demo.demonstrator)
        else:
            i = self._new_group(math.nan, demo.demonstrator)
        self._fold(i, demo)
        if demo.demonstrator is not None and demo.labelled:
            total, n = self._label_sums[i]
            self._label_sums[i] = (total + demo.proficiency, n + 1)
            self._levels[i] = (total + demo.proficiency) / (n + 1)  # the mean given label

    def add(self, demo: Demonstration) -> None:
        """Fold one demonstration into its proficiency group (validated against the sizes)."""
        problem = validate_demonstration(demo, self.n_states, self.n_actions)
        if problem is not None:
            raise ValueError(problem)
        if demo.demonstrator is not None and self._by_demonstrator is None:
            self._by_demonstrator = self._label_groups()  # all without ids so far
        self._fold(self._level_index(demo.proficiency), demo)
        if self._by_demonstrator is not None:
            self._by_demonstrator._fold_by_demonstrator(demo)

    def _label_groups(self) -> DemonstrationCounts:
        """A copy of the label groups alone (no per-demonstrator groups)."""
        other = DemonstrationCounts(self.n_states, self.n_actions, self.discount)
        other._levels = list(self._levels)
        other._state_action = [a.copy() for a in self._state_action]
        other._discounted = [a.copy() for a in self._discounted]
        other._starts = [a.copy() for a in self._starts]
        other._n_demos = list(self._n_demos)
        other._keys = list(self._keys)
        other._label_sums = list(self._label_sums)
        other._routes = [dict(r) for r in self._routes]
        other._goal_demos = list(self._goal_demos)
        return other

    def by_demonstrator(self) -> DemonstrationCounts:
        """Groups by demonstrator id, each with the mean of its given labels as its proficiency
        (NaN if none was labelled) and its id in ``demonstrators``; demonstrations without an id
        grouped by label as here. Without any ids: a copy of these label groups, bit for bit."""
        if self._by_demonstrator is None:
            return self._label_groups()
        return self._by_demonstrator._label_groups()

    @property
    def demonstrators(self) -> list[DemonstratorId | None]:
        """Each group's demonstrator id (None for a group by label)."""
        return list(self._keys)

    @property
    def has_demonstrators(self) -> bool:
        """Whether any demonstration carried a demonstrator id."""
        return self._by_demonstrator is not None or any(k is not None for k in self._keys)

    @property
    def unlabelled(self) -> int:
        """How many demonstrations have no proficiency label (NaN)."""
        return int(sum(n for n, level in zip(self._n_demos, self._levels) if math.isnan(level)))

    def copy(self) -> DemonstrationCounts:
        other = self._label_groups()
        if self._by_demonstrator is not None:
            other._by_demonstrator = self._by_demonstrator._label_groups()
        return other

    def lifted(self, offset: int, n_states: int) -> DemonstrationCounts:
        """These counts in a larger MDP of `n_states` whose states offset .. offset + S are
        these (one world of a union, core.worlds.union): the same groups, states moved, so a
        fit on the union scores them exactly as a fit on their own world would."""
        if offset < 0 or offset + self.n_states > n_states:
            raise ValueError(f"states {offset}..{offset + self.n_states} do not fit in "
                             f"{n_states}")
        other = DemonstrationCounts(n_states, self.n_actions, self.discount)
        moved = slice(offset, offset + self.n_states)
        for name in ("_state_action", "_discounted", "_starts"):
            arrays = []
            for array in getattr(self, name):
                wide = np.zeros((n_states, *array.shape[1:]))
                wide[moved] = array
                arrays.append(wide)
            setattr(other, name, arrays)
        other._levels, other._n_demos = list(self._levels), list(self._n_demos)
        other._keys, other._label_sums = list(self._keys), list(self._label_sums)
        other._goal_demos = list(self._goal_demos)
        other._routes = [{(s + offset, last + offset, a, g if g == END_GOAL else g + offset): n
                          for (s, last, a, g), n in routes.items()} for routes in self._routes]
        if self._by_demonstrator is not None:
            other._by_demonstrator = self._by_demonstrator.lifted(offset, n_states)
        return other

    def coarsened(self, cell_of: np.ndarray, move_of: np.ndarray, end_of: np.ndarray,
                  n_states: int, n_actions: int, stay: int) -> DemonstrationCounts:
        """These counts on a coarser grid of `n_states` cells (core.worlds.coarse): a
        (state, action) pair counts as the coarse move move_of[s, a] out of cell_of[s] (dropped
        where -1); a route runs from its start's cell to end_of[last state, last action],
        recorded as a `stay` there so that it ends in that cell, heading for its goal's cell
        (dropped where one of them is -1). Starts and discounted visits are summed by cell."""
        other = DemonstrationCounts(n_states, n_actions, self.discount)
        kept = cell_of >= 0
        for array in self._state_action:
            moves = np.zeros((n_states, n_actions))
            made = move_of >= 0
            np.add.at(moves, (np.broadcast_to(cell_of[:, None], move_of.shape)[made],
                              move_of[made]), array[made])
            other._state_action.append(moves)
        for name in ("_discounted", "_starts"):
            pooled = []
            for array in getattr(self, name):
                values = np.zeros(n_states)
                np.add.at(values, cell_of[kept], array[kept])
                pooled.append(values)
            setattr(other, name, pooled)
        other._levels, other._n_demos = list(self._levels), list(self._n_demos)
        other._keys, other._label_sums = list(self._keys), list(self._label_sums)
        other._goal_demos = list(self._goal_demos)
        other._routes = []
        for routes in self._routes:
            coarse: dict[tuple[int, int, int, int], int] = {}
            for (start, last, action, goal), n in routes.items():
                ends = (int(cell_of[start]), int(end_of[last, action]),
                        END_GOAL if goal == END_GOAL else int(cell_of[goal]))
                if min(ends[0], ends[1]) < 0 or (goal != END_GOAL and ends[2] < 0):
                    continue
                key = (ends[0], ends[1], stay, ends[2])
                coarse[key] = coarse.get(key, 0) + n
            other._routes.append(coarse)
        if self._by_demonstrator is not None:
            other._by_demonstrator = self._by_demonstrator.coarsened(
                cell_of, move_of, end_of, n_states, n_actions, stay)
        return other

    def merge(self, other: DemonstrationCounts) -> None:
        """Fold another's demonstrations in (the same sizes): each of its groups into the
        group of the same label, or of the same demonstrator, as adding them one by one
        would; the per-demonstrator groups too where either has them."""
        if (other.n_states, other.n_actions, other.discount) != (
                self.n_states, self.n_actions, self.discount):
            raise ValueError("only counts of the same MDP sizes and discount merge")
        if self._by_demonstrator is not None or other._by_demonstrator is not None:
            mine = self.by_demonstrator()
            mine._merge_groups(other.by_demonstrator())
            self._merge_groups(other)
            self._by_demonstrator = mine
        else:
            self._merge_groups(other)

    def _merge_groups(self, other: DemonstrationCounts) -> None:
        for j, key in enumerate(other._keys):
            if key is None:
                i = self._level_index(other._levels[j])
            elif key in self._keys:
                i = self._keys.index(key)
            else:
                i = self._new_group(math.nan, key)
            self._state_action[i] += other._state_action[j]
            self._discounted[i] += other._discounted[j]
            self._starts[i] += other._starts[j]
            self._n_demos[i] += other._n_demos[j]
            self._goal_demos[i] += other._goal_demos[j]
            for route, n in other._routes[j].items():
                self._routes[i][route] = self._routes[i].get(route, 0) + n
            if key is not None:
                total, n = (a + b for a, b in zip(self._label_sums[i], other._label_sums[j]))
                self._label_sums[i] = (total, n)
                self._levels[i] = total / n if n else math.nan

    def subset(self, keep: Callable[[float], bool]) -> DemonstrationCounts:
        """Only the proficiency groups for which keep(proficiency) is true (by label only)."""
        other = DemonstrationCounts(self.n_states, self.n_actions, self.discount)
        for i, level in enumerate(self._levels):
            if keep(level):
                other._levels.append(level)
                other._state_action.append(self._state_action[i].copy())
                other._discounted.append(self._discounted[i].copy())
                other._starts.append(self._starts[i].copy())
                other._n_demos.append(self._n_demos[i])
                other._keys.append(self._keys[i])
                other._label_sums.append(self._label_sums[i])
                other._routes.append(dict(self._routes[i]))
                other._goal_demos.append(self._goal_demos[i])
        return other

    def at(self, proficiency: float) -> DemonstrationCounts:
        """The group of one proficiency, matched as demonstrations are grouped (within
        PROFICIENCY_RESOLUTION)."""
        return self.subset(lambda level: abs(level - proficiency) < PROFICIENCY_RESOLUTION)

    @property
    def proficiencies(self) -> np.ndarray:
        return np.array(self._levels, dtype=np.float64)

    @property
    def state_action(self) -> np.ndarray:
        """(levels, S, A) counts of (state, action) pairs."""
        return np.array(self._state_action).reshape(-1, self.n_states, self.n_actions)

    @property
    def good_departures(self) -> np.ndarray:
        """(S,) how often demonstrators rated above 0 left each state (what experts drive
        through; unlabelled groups are not counted)."""
        departures = np.zeros(self.n_states)
        for level, counts in zip(self._levels, self._state_action):
            if level > 0:  # NaN (unlabelled) is not
                departures += counts.sum(axis=1)
        return departures

    @property
    def discounted_visits(self) -> np.ndarray:
        """(levels, S) sums over demonstrations of gamma^t [s_t = s]."""
        return np.array(self._discounted).reshape(-1, self.n_states)

    @property
    def start_counts(self) -> np.ndarray:
        return np.array(self._starts).reshape(-1, self.n_states)

    @property
    def n_demonstrations(self) -> np.ndarray:
        return np.array(self._n_demos, dtype=np.int64)

    @property
    def total(self) -> int:
        return int(sum(self._n_demos))

    @property
    def routes(self) -> list[np.ndarray]:
        """Per group, its goal-directed demonstrations as (n, 5) int rows: start, last state,
        last action, goal (END_GOAL: where it ends), how many; one row per segment of at most
        ROUTE_SEGMENT_STEPS steps."""
        return [np.array([(*key, n) for key, n in sorted(r.items())], dtype=np.int64
                         ).reshape(-1, 5) for r in self._routes]

    @property
    def goal_directed(self) -> bool:
        """Whether there are demonstrations and every one carries a goal."""
        return self.total > 0 and self._goal_demos == self._n_demos

    def feature_expectations(self, features: np.ndarray) -> np.ndarray:
        """(levels, F) mean discounted feature counts per demonstration of each group."""
        per_demo = self.discounted_visits / np.maximum(self.n_demonstrations, 1)[:, None]
        return per_demo @ features


def pack_demonstrations(demos: list[Demonstration]) -> dict[str, np.ndarray]:
    """The DEMOS.npz layout: concatenated states/actions, lengths and proficiency per demo
    (NaN: unlabelled), a demonstrator int per demo when any has one (then all must), and a
    goal per demo when any has one (NO_GOAL_CODE for none)."""
    arrays = {
        "states": np.concatenate([d.states for d in demos]) if demos else np.zeros(0, np.int64),
        "actions": np.concatenate([d.actions for d in demos]) if demos else np.zeros(0, np.int64),
        "lengths": np.array([len(d) for d in demos], dtype=np.int64),
        "proficiency": np.array([d.proficiency for d in demos], dtype=np.float64),
    }
    if any(d.demonstrator is not None for d in demos):
        if not all(isinstance(d.demonstrator, int) for d in demos):
            raise ValueError("DEMOS.npz demonstrator ids are ints, one for every demonstration")
        arrays["demonstrator"] = np.array([d.demonstrator for d in demos], dtype=np.int64)
    if any(d.goal is not None for d in demos):
        arrays["goal"] = np.array([NO_GOAL_CODE if d.goal is None else d.goal for d in demos],
                                  dtype=np.int64)
    return arrays


def unpack_demonstrations(
    states: np.ndarray,
    actions: np.ndarray,
    lengths: np.ndarray,
    proficiency: np.ndarray,
    demonstrator: np.ndarray | None = None,
    goal: np.ndarray | None = None,
) -> list[Demonstration]:
    """Inverse of pack_demonstrations (inputs assumed validated; NaN proficiency: unlabelled)."""
    bounds = np.concatenate([[0], np.cumsum(lengths)])
    ids = [None] * len(proficiency) if demonstrator is None else [int(d) for d in demonstrator]
    goals = [None if goal is None or g == NO_GOAL_CODE else int(g)
             for g in (goal if goal is not None else [None] * len(proficiency))]
    demos = []
    for i, p in enumerate(proficiency):
        s, a = states[bounds[i] : bounds[i + 1]], actions[bounds[i] : bounds[i + 1]]
        if math.isnan(p):
            demos.append(Demonstration.unlabelled(s, a, ids[i], goals[i]))
        else:
            demos.append(Demonstration(s, a, p, ids[i], goals[i]))
    return demos
