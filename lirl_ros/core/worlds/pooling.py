"""A map pooled onto learning cells of the user's size, and what is learned there brought back.

A robot's map has 3-5 cm cells; learning on every one of them is rarely what a user wants. A
learning cell is a square block of k x k map cells sharing the map's origin (k = cell_size /
resolution, a whole number). The rule for a block (docs/maps.md, "Learning cells"):

- **occupied** when any of its map cells is occupied (its value is the block's highest), so a
  wall thinner than a learning cell stays a wall (with 4-connected moves a chain of blocked
  blocks that touch only at corners still separates the two sides);
- else **unknown** when more than half of its map cells are unknown (a block past the map's
  edge counts only the map cells it covers);
- else **free**, with the highest known value of its map cells.

A feature layer is averaged over the known map cells of each block (NaN where none is known).
What is learned on the blocks goes back block by block (``to_map``): every map cell takes its
block's value, so the cost map has the map's own resolution, origin and size; a free map cell
inside a blocked block takes the value of the nearest free block (``fill_blocked``), so the
cost map's lethal cells are the map's own and a door stays as wide as the map draws it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy import ndimage

from lirl_ros.core.worlds.world import GridGeometry

__all__ = ["MAX_FACTOR", "MapCells", "Pooling", "learning_pooling", "map_cells_of"]

#: Padding past the map's edge in a block (below every occupancy value, unknown's -1 included).
_OUTSIDE = -2.0
#: At most this many map cells a side in one learning cell (a 5 cm map: 1 m learning cells).
MAX_FACTOR = 20
#: How close cell_size / resolution must be to a whole number (relative), for decimal sizes.
FACTOR_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Pooling:
    """k x k map cells per learning cell; ``map`` is the input's geometry, ``cells`` the
    learning grid's (same origin, resolution k times the map's)."""

    factor: int
    map: GridGeometry
    cells: GridGeometry

    @staticmethod
    def for_cell_size(geometry: GridGeometry, cell_size: float | None) -> Pooling:
        """The pooling that gives learning cells of `cell_size` metres (None or 0: the map's
        own); ValueError unless it is a whole multiple of the map's resolution."""
        if cell_size is None or cell_size == 0:
            return Pooling(1, geometry, geometry)
        if not (math.isfinite(cell_size) and cell_size > 0):
            raise ValueError(f"cell_size must be a positive number of metres, got {cell_size}")
        ratio = cell_size / geometry.resolution
        factor = round(ratio)
        if factor > MAX_FACTOR:
            raise ValueError(f"cell_size {cell_size:g} m is more than {MAX_FACTOR} map cells of "
                             f"{geometry.resolution:g} m")
        if factor < 1 or abs(ratio - factor) > FACTOR_TOLERANCE * max(1.0, ratio):
            raise ValueError(
                f"cell_size {cell_size:g} m is not a whole multiple of the map's resolution "
                f"{geometry.resolution:g} m (try {max(1, factor) * geometry.resolution:g})")
        cells = GridGeometry(-(-geometry.width // factor), -(-geometry.height // factor),
                             geometry.resolution * factor, geometry.origin)
        return Pooling(factor, geometry, cells)

    def _blocks(self, values: np.ndarray, fill: float) -> np.ndarray:
        """(cells.height, cells.width, k*k) view of the map's values, padded with `fill`."""
        k, fine, coarse = self.factor, self.map, self.cells
        grid = np.asarray(values, dtype=np.float64).reshape(fine.height, fine.width)
        padded = np.full((coarse.height * k, coarse.width * k), fill)
        padded[: fine.height, : fine.width] = grid
        return (padded.reshape(coarse.height, k, coarse.width, k)
                .transpose(0, 2, 1, 3).reshape(coarse.height, coarse.width, k * k))

    def occupancy(self, values: np.ndarray, occupied_threshold: int) -> np.ndarray:
        """The learning cells' occupancy (int16, -1..100) by the module's rule."""
        if self.factor == 1:
            return np.asarray(values).astype(np.int16).ravel()
        blocks = self._blocks(values, _OUTSIDE)
        known = blocks >= 0
        inside = blocks > _OUTSIDE
        occupied = blocks.max(axis=2) >= occupied_threshold
        unknown = ~occupied & (known.sum(axis=2) * 2 < inside.sum(axis=2))
        out = np.where(unknown, -1, np.where(known, blocks, -1).max(axis=2))
        return out.astype(np.int16).ravel()

    def layer(self, values: np.ndarray) -> np.ndarray:
        """A feature layer's mean over each learning cell's known map cells (NaN: none)."""
        if self.factor == 1:
            return np.asarray(values, dtype=np.float64).ravel()
        blocks = self._blocks(values, math.nan)
        known = np.isfinite(blocks)
        total = np.where(known, blocks, 0.0).sum(axis=2)
        count = known.sum(axis=2)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(count > 0, total / count, math.nan).ravel()

    def fill_blocked(self, values: np.ndarray, blocked: np.ndarray) -> np.ndarray:
        """Values per learning cell with each blocked one set to its nearest free one's."""
        values = np.asarray(values).ravel()
        blocked = np.asarray(blocked, dtype=bool).reshape(self.cells.height, self.cells.width)
        if not blocked.any() or blocked.all():
            return values.copy()
        _, (rows, cols) = ndimage.distance_transform_edt(blocked, return_indices=True)
        return values[(rows * self.cells.width + cols).ravel()]

    def to_map(self, values: np.ndarray) -> np.ndarray:
        """Values per learning cell as values per map cell (each takes its block's)."""
        values = np.asarray(values)
        if values.shape[0] != self.cells.n_cells:
            raise ValueError(f"expected {self.cells.n_cells} learning-cell values, got "
                             f"{values.shape[0]}")
        if self.factor == 1:
            return values.copy()
        return values[self.cell_of_map()]

    def cell_of_map(self) -> np.ndarray:
        """Each map cell's learning cell (int (map cells,))."""
        k = self.factor
        rows = np.arange(self.map.height) // k
        cols = np.arange(self.map.width) // k
        return (rows[:, None] * self.cells.width + cols[None, :]).ravel()


def learning_pooling(geometry: GridGeometry, cell_size: float | None, max_cells: int,
                     option: str = "cell_size") -> Pooling:
    """The pooling for `cell_size` when its learning cells are at most `max_cells`, checked
    before any world is built (a world's cost grows with its cells); else ValueError with the
    smallest larger cell size that fits, `option` naming the knob (a parameter, a flag). The
    one rule for map messages (core.worlds.mapinput) and map files (core.worlds.mapio)."""
    pooling = Pooling.for_cell_size(geometry, cell_size)
    cells = pooling.cells
    if cells.n_cells <= max_cells:
        return pooling
    fits = [k for k in range(pooling.factor + 1, MAX_FACTOR + 1)
            if -(-geometry.width // k) * -(-geometry.height // k) <= max_cells]
    hint = ("" if not fits else f"; a larger {option} (a multiple of the map's "
            f"{geometry.resolution:g} m, e.g. {fits[0] * geometry.resolution:g}) learns on "
            "fewer cells")
    raise ValueError(f"{cells.width}x{cells.height} learning cells are more than "
                     f"{max_cells}{hint}")


@dataclass(frozen=True, eq=False)
class MapCells:
    """Where a world's learning cells came from: the pooling and the map's own blocked cells,
    so that what is learned goes back to the robot in the map's geometry."""

    pooling: Pooling
    map_blocked: np.ndarray  # bool (map cells,)
    #: The feature layers on the map's own cells (what a model's reward per map cell needs);
    #: None where they were not kept (a WORLD.npz written before map_layers was kept).
    map_layers: Mapping[str, np.ndarray] | None = None

    def __post_init__(self) -> None:
        n = self.pooling.map.n_cells
        blocked = np.asarray(self.map_blocked, dtype=bool).ravel()
        if blocked.shape != (n,):
            raise ValueError(f"map_blocked must have {n} cells, got {blocked.shape}")
        blocked.flags.writeable = False
        object.__setattr__(self, "map_blocked", blocked)
        if self.map_layers is not None:
            layers = {}
            for name, values in self.map_layers.items():
                array = np.array(values, dtype=np.float64).ravel()
                if array.shape != (n,):
                    raise ValueError(f"map layer {name!r} must have {n} cells, got "
                                     f"{array.shape}")
                array.flags.writeable = False
                layers[name] = array
            object.__setattr__(self, "map_layers", MappingProxyType(layers))


def map_cells_of(world: Any) -> MapCells:
    """A world's MapCells: its own where it was pooled from a map, else its cells are the
    map's (any World: objectworlds and tabular problems alike)."""
    cells = getattr(world, "map_cells", None)
    if cells is not None:
        return cells
    blocked = world.blocked if world.blocked is not None else np.zeros(world.n_states, bool)
    return MapCells(Pooling(1, world.geometry, world.geometry), blocked)
