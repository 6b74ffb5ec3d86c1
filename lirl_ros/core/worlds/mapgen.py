"""Generated maps with a hidden true reward, for learning on a map without a robot (docs/maps.md).

"rooms": outer walls, a corridor across the map and rooms on both sides of it, made by
recursive division with doorways. "terrain": open ground with obstacle blobs and a winding
lane. Both carry layers "roughness" (smooth noise in [0, 1]) and "preferred_lane" (1 on a lane
band, else 0); terrain leaves a patch of roughness unsurveyed (NaN). The truth is nonlinear in
what the learner sees: +5 on the lane unless the ground is rough, down to -10 on rough ground,
-5 within two cells of an obstacle; on objectworld's scale (-10..5).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import ndimage

from lirl_ros.core.worlds.limits import MAX_GRID_CELLS, MIN_MAP_SIDE
from lirl_ros.core.worlds.mapworld import (
    DEFAULT_DISTANCE_BINS,
    DEFAULT_MOVES,
    MapWorld,
    obstacle_distance,
)
from lirl_ros.core.worlds.world import GridGeometry

__all__ = ["MAP_KINDS", "generate_map", "map_true_reward"]

MapKind = Literal["rooms", "terrain"]
MAP_KINDS: tuple[MapKind, ...] = ("rooms", "terrain")
OCCUPIED = 100
#: A room is not divided further once both its sides are below this many cells.
MIN_ROOM = 7
#: Width of a doorway, in cells.
DOOR = 2
#: Roughness above which ground counts as rough (the truth's penalty ramps up to it).
ROUGH = 0.6


def generate_map(
    width: int,
    height: int,
    seed: int,
    kind: MapKind = "rooms",
    resolution: float = 0.1,
    *,
    determinism: float = 0.7,
    discount: float = 0.9,
    distance_bins: int = DEFAULT_DISTANCE_BINS,
    moves: int = DEFAULT_MOVES,
) -> MapWorld:
    """A map of `kind` with its layers and hidden true reward; deterministic given the seed."""
    if kind not in MAP_KINDS:
        raise ValueError(f"kind must be one of {MAP_KINDS}, got {kind!r}")
    if width < MIN_MAP_SIDE or height < MIN_MAP_SIDE:
        raise ValueError(f"a generated map needs at least {MIN_MAP_SIDE}x{MIN_MAP_SIDE} cells, "
                         f"got {width}x{height}")
    if width * height > MAX_GRID_CELLS:
        raise ValueError(f"a generated map of {width}x{height} cells is larger than any receiver "
                         f"takes ({MAX_GRID_CELLS} cells)")
    rng = np.random.default_rng(seed)
    roughness = _smooth_field(rng, height, width, max(1.5, min(width, height) / 8))
    if kind == "rooms":
        blocked, lane = _rooms(rng, width, height)
        surveyed = np.ones((height, width), dtype=bool)
    else:
        blocked, lane = _terrain(rng, width, height)
        surveyed = _smooth_field(rng, height, width, max(1.5, min(width, height) / 10)) < 0.85
    occupancy = np.where(blocked, OCCUPIED, 0).astype(np.int16)
    geometry = GridGeometry(width, height, resolution)
    seen_roughness = np.where(surveyed, roughness, np.nan)
    layers = {"roughness": seen_roughness.ravel(), "preferred_lane": lane.ravel().astype(float)}
    cells = obstacle_distance(width, height, blocked.ravel())  # what MapWorld computes
    truth = map_true_reward(roughness.ravel(), lane.ravel(), cells, blocked.ravel())
    return MapWorld(geometry, occupancy.ravel(), layers, determinism=determinism,
                    discount=discount, distance_bins=distance_bins, moves=moves,
                    true_reward=truth)


def map_true_reward(
    roughness: np.ndarray, lane: np.ndarray, obstacle_cells: np.ndarray, blocked: np.ndarray
) -> np.ndarray:
    """+5 on the lane where smooth, a penalty ramping to -10 from roughness 0.4 to ROUGH,
    -5 within two cells of an obstacle; blocked cells -10. Clipped to -10..5."""
    rough = np.clip((roughness - (ROUGH - 0.2)) / 0.2, 0.0, 1.0)
    reward = 5.0 * lane * (1.0 - rough) - 10.0 * rough
    reward = np.where(obstacle_cells < 2.0, reward - 5.0, reward)
    return np.clip(np.where(blocked, -10.0, reward), -10.0, 5.0)


def _smooth_field(rng: np.random.Generator, height: int, width: int, sigma: float) -> np.ndarray:
    """Gaussian-filtered white noise, rescaled to [0, 1]."""
    field = ndimage.gaussian_filter(rng.standard_normal((height, width)), sigma, mode="wrap")
    low, high = field.min(), field.max()
    return (field - low) / (high - low) if high > low else np.zeros_like(field)


def _rooms(rng: np.random.Generator, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Walls (outer, corridor sides with doors, recursive room divisions) and the lane: the
    corridor's middle row."""
    blocked = np.zeros((height, width), dtype=bool)
    blocked[0, :] = blocked[-1, :] = blocked[:, 0] = blocked[:, -1] = True
    corridor = 3  # free rows of the corridor
    low = int(rng.integers(height // 3, max(height // 3 + 1, 2 * height // 3 - corridor)))
    high = low + corridor + 1  # wall rows at low and high
    lane = np.zeros((height, width), dtype=bool)
    lane[low + 1 + corridor // 2, 1:-1] = True
    for wall_row, rooms in ((low, (1, low - 1)), (high, (high + 1, height - 2))):
        blocked[wall_row, :] = True
        if rooms[1] - rooms[0] < 1:
            continue
        boxes = _divide(rng, blocked, 1, rooms[0], width - 2, rooms[1])
        for x0, _, x1, _ in boxes:  # a door from each room into the corridor
            door = int(rng.integers(x0, max(x0 + 1, x1 - DOOR + 2)))
            blocked[wall_row, door : min(door + DOOR, x1 + 1)] = False
    return blocked, lane


def _divide(
    rng: np.random.Generator, blocked: np.ndarray, x0: int, y0: int, x1: int, y1: int
) -> list[tuple[int, int, int, int]]:
    """Split the free box [x0, x1] x [y0, y1] by walls with a doorway until rooms are small;
    the rooms' boxes (a loop over rooms, never over cells)."""
    rooms, stack = [], [(x0, y0, x1, y1)]
    while stack:
        a, b, c, d = stack.pop()
        w, h = c - a + 1, d - b + 1
        if max(w, h) < 2 * MIN_ROOM + 1:
            rooms.append((a, b, c, d))
            continue
        if w >= h:  # a vertical wall at column x
            x = int(rng.integers(a + MIN_ROOM, c - MIN_ROOM + 1))
            blocked[b : d + 1, x] = True
            door = int(rng.integers(b, max(b + 1, d - DOOR + 2)))
            blocked[door : min(door + DOOR, d + 1), x] = False
            stack += [(a, b, x - 1, d), (x + 1, b, c, d)]
        else:  # a horizontal wall at row y
            y = int(rng.integers(b + MIN_ROOM, d - MIN_ROOM + 1))
            blocked[y, a : c + 1] = True
            door = int(rng.integers(a, max(a + 1, c - DOOR + 2)))
            blocked[y, door : min(door + DOOR, c + 1)] = False
            stack += [(a, b, c, y - 1), (a, y + 1, c, d)]
    return rooms


def _terrain(
    rng: np.random.Generator, width: int, height: int
) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle blobs (the top 12% of a smooth field) and a winding lane band kept clear."""
    field = _smooth_field(rng, height, width, max(1.0, min(width, height) / 16))
    blocked = field > np.quantile(field, 0.88)
    ys, xs = np.mgrid[0:height, 0:width]
    phase = rng.uniform(0, 2 * np.pi)
    centre = height / 2 + height / 5 * np.sin(2 * np.pi * xs / width + phase)
    lane = np.abs(ys + 0.5 - centre) < 1.5
    blocked &= ~ndimage.binary_dilation(lane)  # the lane and its shoulders are clear
    return blocked, lane
