"""The world protocol: what the learner, EVD, plots and commands need from any kind of world.

A world is a grid of cells (state s = y * width + x, as nav_msgs/OccupancyGrid orders its data)
with a tabular MDP over those cells, a feature matrix with named columns, an optional true
reward (for EVD), an optional mask of blocked cells (absorbing, never a start: EVD averages
over the free cells, plots grey them out) and an id that names the problem. ObjectWorld is one
implementation; GridWorld is the plain one, built from arrays (a corridor, a WORLD.npz file).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from lirl_ros.core.engine.evd import uniform_start
from lirl_ros.core.engine.mdp import MDP

__all__ = ["GridGeometry", "GridWorld", "World", "check_world", "start_distribution"]


@dataclass(frozen=True)
class GridGeometry:
    """Cells of `resolution` metres; the cell (0, 0) corner at `origin` (x, y, yaw) in the
    map frame, as nav_msgs/MapMetaData has it."""

    width: int
    height: int
    resolution: float = 1.0
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise ValueError(f"a grid needs at least one cell, got {self.width}x{self.height}")
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise ValueError(f"resolution must be a positive number, got {self.resolution}")
        if len(self.origin) != 3 or not all(math.isfinite(v) for v in self.origin):
            raise ValueError(f"origin must be three finite numbers (x, y, yaw), got {self.origin}")

    @property
    def n_cells(self) -> int:
        return self.width * self.height

    def cell_centres(self, states: np.ndarray | Sequence[int]) -> np.ndarray:
        """(N, 2) map-frame coordinates of the centres of the given states' cells."""
        states = np.asarray(states, dtype=np.int64)
        local = np.column_stack([states % self.width + 0.5, states // self.width + 0.5])
        local = local * self.resolution
        x0, y0, yaw = self.origin
        c, s = math.cos(yaw), math.sin(yaw)
        return np.column_stack(
            [x0 + c * local[:, 0] - s * local[:, 1], y0 + s * local[:, 0] + c * local[:, 1]]
        )


@runtime_checkable
class World(Protocol):
    """Any world the learner can learn in; see the module docstring."""

    @property
    def world_id(self) -> str: ...

    @property
    def geometry(self) -> GridGeometry: ...

    @property
    def mdp(self) -> MDP: ...

    @property
    def feature_matrix(self) -> np.ndarray: ...

    @property
    def feature_names(self) -> tuple[str, ...]: ...

    @property
    def true_reward(self) -> np.ndarray | None: ...

    @property
    def blocked(self) -> np.ndarray | None: ...

    @property
    def n_states(self) -> int: ...


def start_distribution(world: World) -> np.ndarray:
    """EVD's start states: uniform over the world's free cells."""
    return uniform_start(world.n_states, world.blocked)


def check_world(world: World) -> None:
    """ValueError unless geometry, MDP, features and truth agree on the number of states."""
    n = world.mdp.n_states
    if world.geometry.n_cells != n:
        raise ValueError(
            f"the grid has {world.geometry.n_cells} cells but the MDP {n} states"
        )
    features = world.feature_matrix
    if features.ndim != 2 or features.shape[0] != n:
        raise ValueError(f"features must be ({n}, F), got {features.shape}")
    if len(world.feature_names) != features.shape[1]:
        raise ValueError(
            f"{len(world.feature_names)} feature names for {features.shape[1]} features"
        )
    truth = world.true_reward
    if truth is not None and np.shape(truth) != (n,):
        raise ValueError(f"true reward must be ({n},), got {np.shape(truth)}")
    blocked = world.blocked
    if blocked is not None and (np.shape(blocked) != (n,) or np.all(blocked)):
        raise ValueError(f"blocked must be a ({n},) mask with at least one free cell")


@dataclass(frozen=True, eq=False)
class GridWorld:
    """A world from arrays: any MDP over a width x height grid, its features and names."""

    world_id: str
    geometry: GridGeometry
    mdp: MDP
    feature_matrix: np.ndarray
    feature_names: tuple[str, ...] = ()
    true_reward: np.ndarray | None = None
    blocked: np.ndarray | None = None

    def __post_init__(self) -> None:
        features = np.asarray(self.feature_matrix, dtype=np.float64)
        object.__setattr__(self, "feature_matrix", features)
        if not self.feature_names and features.ndim == 2:
            names = tuple(f"feature {i}" for i in range(features.shape[1]))
            object.__setattr__(self, "feature_names", names)
        else:
            object.__setattr__(self, "feature_names", tuple(self.feature_names))
        if self.true_reward is not None:
            object.__setattr__(
                self, "true_reward", np.asarray(self.true_reward, dtype=np.float64)
            )
        if self.blocked is not None:
            object.__setattr__(self, "blocked", np.asarray(self.blocked, dtype=bool))
        check_world(self)

    @property
    def n_states(self) -> int:
        return self.mdp.n_states
