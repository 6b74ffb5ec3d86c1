"""Objectworld (Levine et al. 2011), exactly as Levine's IRL toolkit builds it (REFERENCE.md).

Grid n x n, state s = y * n + x; actions stay, y+1, x+1, y-1, x-1 (a move into a wall stays);
the intended outcome with probability ``determinism`` and each other action's outcome with
(1 - determinism) / 4. Each cell holds an object with probability 0.05; outer and inner colours
are uniform. The true reward is on the toolkit's scale (x5): +5 near outer colours 1 and 2,
-10 near colour 1 only, 0 elsewhere.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.worlds.world import GridGeometry

__all__ = [
    "ACTION_OFFSETS",
    "FEATURE_KINDS",
    "NO_SEED",
    "OBJECT_DENSITY",
    "OBJECT_PALETTE",
    "REWARD_SCALE",
    "ObjectWorld",
    "object_colour",
    "objectworld_id",
]

#: (dx, dy) of each action: stay, y+1, x+1, y-1, x-1.
ACTION_OFFSETS = np.array([[0, 0], [0, 1], [1, 0], [0, -1], [-1, 0]], dtype=np.int64)
REWARD_SCALE = 5.0
OBJECT_DENSITY = 0.05
#: How objects of colours 1..C are drawn (plots and viewer markers): distinct hues, cycled.
OBJECT_PALETTE = ("#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
                  "#bcbd22", "#7f7f7f")


def object_colour(colour: int) -> str:
    """The hex colour an object colour (1-based) is drawn in."""
    return OBJECT_PALETTE[(int(colour) - 1) % len(OBJECT_PALETTE)]
FeatureKind = Literal["binary", "continuous"]
FEATURE_KINDS: tuple[FeatureKind, ...] = ("binary", "continuous")
#: The seed a hand-made world (seed None) carries in messages and in its id.
NO_SEED = -1


@dataclass(frozen=True, eq=False)
class ObjectWorld:
    """One objectworld: its objects, MDP, features and true reward, all derived once.

    It is a World (lirl_ros.core.worlds.world): ``feature_kind`` picks the features a learner sees
    (``feature_matrix``), and ``world_id`` is objectworld_id's name unless one is given (a
    recorded or foreign world keeps the name it came with).
    """

    size: int
    n_colors: int
    objects: np.ndarray  # (N, 4) int: x, y, inner colour, outer colour (colours 1-based)
    determinism: float = 0.7
    discount: float = 0.9
    seed: int | None = None
    feature_kind: FeatureKind = "binary"
    world_id: str = ""
    mdp: MDP = field(init=False, repr=False)
    distances: np.ndarray = field(init=False, repr=False)  # (S, 2C): outer 1..C, inner 1..C
    true_reward: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.size < 2:
            raise ValueError(f"size must be at least 2, got {self.size}")
        if self.n_colors < 2:
            raise ValueError(f"n_colors must be at least 2, got {self.n_colors}")
        if not 0.0 <= self.determinism <= 1.0:
            raise ValueError(f"determinism must lie in [0, 1], got {self.determinism}")
        if self.feature_kind not in FEATURE_KINDS:
            raise ValueError(
                f"feature_kind must be one of {FEATURE_KINDS}, got {self.feature_kind!r}"
            )
        objects = np.asarray(self.objects, dtype=np.int64).reshape(-1, 4)
        if objects.size:
            if objects[:, :2].min() < 0 or objects[:, :2].max() >= self.size:
                raise ValueError("object positions must lie inside the grid")
            if objects[:, 2:].min() < 1 or objects[:, 2:].max() > self.n_colors:
                raise ValueError(f"object colours must lie in 1..{self.n_colors}")
        object.__setattr__(self, "objects", objects)
        object.__setattr__(self, "mdp", _grid_mdp(self.size, self.determinism, self.discount))
        object.__setattr__(self, "distances", _colour_distances(self.size, self.n_colors, objects))
        object.__setattr__(self, "true_reward", _true_reward(self.distances, self.n_colors))
        if not self.world_id:
            object.__setattr__(self, "world_id", objectworld_id(
                self.size, self.n_colors, self.seed, self.determinism, self.discount,
                self.feature_kind, objects,
            ))

    @classmethod
    def generate(
        cls,
        size: int = 32,
        n_colors: int = 2,
        seed: int = 0,
        determinism: float = 0.7,
        discount: float = 0.9,
        feature_kind: FeatureKind = "binary",
    ) -> ObjectWorld:
        """A random world: each cell holds an object with probability 0.05, colours uniform."""
        rng = np.random.default_rng(seed)
        occupied = rng.random(size * size) < OBJECT_DENSITY
        cells = np.flatnonzero(occupied)
        count = len(cells)
        inner = rng.integers(1, n_colors + 1, size=count)
        outer = rng.integers(1, n_colors + 1, size=count)
        objects = np.column_stack([cells % size, cells // size, inner, outer])
        return cls(size, n_colors, objects, determinism, discount, seed, feature_kind)

    @property
    def n_states(self) -> int:
        return self.size * self.size

    @property
    def blocked(self) -> None:
        """No cell of an objectworld is blocked."""
        return None

    @property
    def geometry(self) -> GridGeometry:
        """One metre per cell, origin at (0, 0): the frame the simulator publishes in."""
        return GridGeometry(self.size, self.size)

    @cached_property
    def feature_matrix(self) -> np.ndarray:
        """The features of ``feature_kind``, built once (callers must not write to it)."""
        return self.features(self.feature_kind)

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Column names of feature_matrix: 'outer 1 < 3' is [distance to outer colour 1 < 3]."""
        sources = [f"outer {c}" for c in range(1, self.n_colors + 1)]
        sources += [f"inner {c}" for c in range(1, self.n_colors + 1)]
        if self.feature_kind == "continuous":
            return tuple(f"distance to {name}" for name in sources)
        return tuple(f"{name} < {d}" for name in sources for d in range(1, self.size))

    def with_features(self, feature_kind: FeatureKind) -> ObjectWorld:
        """The same objects and MDP parameters seen through other features."""
        return ObjectWorld(self.size, self.n_colors, self.objects, self.determinism,
                           self.discount, self.seed, feature_kind)

    def features(self, kind: FeatureKind = "binary") -> np.ndarray:
        """Continuous: the 2C colour distances. Binary: [distance < d] for d = 1..n-1 each."""
        if kind == "continuous":
            return self.distances.copy()
        if kind == "binary":
            thresholds = np.arange(1, self.size, dtype=np.float64)
            binary = self.distances[:, :, None] < thresholds[None, None, :]
            return binary.reshape(self.n_states, -1).astype(np.float64)
        raise ValueError(f"feature kind must be 'binary' or 'continuous', got {kind!r}")

    def coordinates(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of state indices."""
        states = np.asarray(states)
        return states % self.size, states // self.size


def _grid_mdp(size: int, determinism: float, discount: float) -> MDP:
    n_states, n_actions = size * size, len(ACTION_OFFSETS)
    xs, ys = np.meshgrid(np.arange(size), np.arange(size))
    x, y = xs.ravel(), ys.ravel()  # state s = y * size + x
    outcome = np.empty((n_states, n_actions), dtype=np.int64)
    for a, (dx, dy) in enumerate(ACTION_OFFSETS):
        nx, ny = x + dx, y + dy
        inside = (nx >= 0) & (nx < size) & (ny >= 0) & (ny < size)
        outcome[:, a] = np.where(inside, ny * size + nx, y * size + x)
    # Successor k of (s, a) is the outcome of action k; the intended one carries `determinism`.
    successors = np.broadcast_to(outcome[:, None, :], (n_states, n_actions, n_actions)).copy()
    slip = (1.0 - determinism) / (n_actions - 1)
    probabilities = np.full((n_states, n_actions, n_actions), slip)
    probabilities[:, np.arange(n_actions), np.arange(n_actions)] = determinism
    return MDP(successors, probabilities, discount)


def _colour_distances(size: int, n_colors: int, objects: np.ndarray) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(size), np.arange(size))
    cells = np.column_stack([xs.ravel(), ys.ravel()]).astype(np.float64)
    missing = np.sqrt(2.0) * size
    columns = []
    for colour_column in (3, 2):  # outer colours first, then inner
        for colour in range(1, n_colors + 1):
            placed = objects[objects[:, colour_column] == colour, :2].astype(np.float64)
            if len(placed) == 0:
                columns.append(np.full(len(cells), missing))
                continue
            diff = cells[:, None, :] - placed[None, :, :]
            columns.append(np.sqrt((diff**2).sum(axis=2)).min(axis=1))
    return np.column_stack(columns)


def _true_reward(distances: np.ndarray, n_colors: int) -> np.ndarray:
    near_first = distances[:, 0] < 3.0
    near_second = distances[:, 1] < 2.0
    reward = np.where(near_first, np.where(near_second, 1.0, -2.0), 0.0)
    return REWARD_SCALE * reward


def objectworld_id(
    size: int,
    n_colors: int,
    seed: int | None,
    determinism: float,
    discount: float,
    feature_kind: str,
    objects: np.ndarray,
) -> str:
    """A deterministic name for a world: its parameters, readable, plus a hash of everything.

    Two processes that build the same world agree on its id without talking to each other,
    and any change of an object or parameter changes the hash.
    """
    objects = np.ascontiguousarray(np.asarray(objects, dtype="<i8").reshape(-1, 4))
    seed_value = NO_SEED if seed is None else int(seed)
    digest = hashlib.sha256()
    digest.update(
        f"{int(size)}|{int(n_colors)}|{seed_value}|{float(determinism)!r}|"
        f"{float(discount)!r}|{feature_kind}|".encode()
    )
    digest.update(objects.tobytes())
    return f"ow{int(size)}c{int(n_colors)}s{seed_value}-{digest.hexdigest()[:12]}"
