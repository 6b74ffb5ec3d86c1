"""Generated maps with Nav2-style filter masks and a hidden cost, for robot-log benches and tests.

A generated map's walls (core.worlds.mapgen, rooms or terrain) plus what Nav2 users draw on
their maps: keepout zones (a keepout filter mask: 100 inside, 0 outside) and slow zones (a speed
filter mask: the speed limit in percent, 0 = no limit). The hidden reward a good driver routes
on: -1 a cell everywhere (every step costs), -10 inside a keepout zone, -4 in a slow zone. The
learner sees the masks as layers (value / 100), never the reward.
"""

from __future__ import annotations

import numpy as np

from lirl_ros.core.worlds.mapgen import MapKind, generate_map
from lirl_ros.core.worlds.mapworld import DEFAULT_MOVES, MapWorld

__all__ = ["KEEPOUT_LAYER", "SPEED_LAYER", "zoned_map"]

KEEPOUT_LAYER = "keepout"
SPEED_LAYER = "speed"
#: The hidden reward: a step, inside a keepout zone, inside a slow zone.
STEP_REWARD, KEEPOUT_REWARD, SLOW_REWARD = -1.0, -10.0, -4.0
#: The speed filter's limit inside a slow zone (percent of the robot's top speed).
SLOW_LIMIT = 40


def _rectangles(rng: np.random.Generator, width: int, height: int, count: int,
                side: tuple[int, int]) -> np.ndarray:
    """A mask of `count` axis-aligned rectangles with sides in `side` (cells)."""
    mask = np.zeros((height, width), dtype=bool)
    for _ in range(count):
        w = int(rng.integers(side[0], side[1] + 1))
        h = int(rng.integers(side[0], side[1] + 1))
        x = int(rng.integers(1, max(2, width - w - 1)))
        y = int(rng.integers(1, max(2, height - h - 1)))
        mask[y : y + h, x : x + w] = True
    return mask


def zoned_map(width: int, height: int, seed: int, kind: MapKind = "terrain",
              resolution: float = 0.05, keepouts: int = 3, slow_zones: int = 2,
              moves: int = DEFAULT_MOVES) -> MapWorld:
    """A map with keepout and speed masks as layers and the hidden reward as its truth;
    deterministic given the seed. Zones are sized to the map (a tenth to a fifth of its side)."""
    base = generate_map(width, height, seed, kind, resolution)
    rng = np.random.default_rng([seed, 1])
    side = (max(2, min(width, height) // 10), max(3, min(width, height) // 5))
    blocked = base.blocked.reshape(height, width)
    keepout = _rectangles(rng, width, height, keepouts, side) & ~blocked
    slow = _rectangles(rng, width, height, slow_zones, side) & ~blocked & ~keepout
    reward = np.full((height, width), STEP_REWARD)
    reward[slow] = SLOW_REWARD
    reward[keepout] = KEEPOUT_REWARD
    layers = {KEEPOUT_LAYER: np.where(keepout, 1.0, 0.0).ravel(),
              SPEED_LAYER: np.where(slow, SLOW_LIMIT / 100.0, 0.0).ravel()}
    return MapWorld(base.geometry, base.occupancy, layers, determinism=base.determinism,
                    discount=base.discount, moves=moves, true_reward=reward.ravel())
