"""A coarse start: a cold fit on a fine map first learns the same drives on coarser learning
cells, and the fit on the map's own cells starts from that model (docs/maps.md, "Coarse
starts").

The features mean the same at every cell size (distances in metres, layers as fractions), so a
model learned on the coarse cells predicts a reward for every fine cell, and the fine fit runs
once, warm, from it, instead of its restarts: each restart's evaluation on a 5 cm map costs a
sparse LU and two solves per goal on every map cell. The coarse problem is the fine counts seen
on the coarse grid (a restriction, as in multigrid): a move between two cells of one coarse cell
vanishes, one across their border is the coarse move it crosses, a route runs between its ends'
coarse cells. Moves into a cell the coarse grid blocks (any of its map cells blocked, the
pooling rule) are dropped, so there the coarse routes lose a step; only the start is
approximate, the fine fit scores every move.
"""

from __future__ import annotations

import numpy as np

from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.goals import move_graph
from lirl_ros.core.worlds.mapworld import MapWorld, action_offsets, pooled_map_world
from lirl_ros.core.worlds.pooling import MAX_FACTOR

__all__ = ["coarse_counts", "coarse_world"]


def coarse_world(world: object, cell_size: float) -> MapWorld | None:
    """The world's map on learning cells of about `cell_size` metres (the nearest whole number
    of its cells, at most pooling's MAX_FACTOR), or None where there is no coarse start: not a
    map world, cell_size 0, or cells less than twice the world's own."""
    if not isinstance(world, MapWorld) or not cell_size > 0:
        return None
    resolution = world.geometry.resolution
    factor = min(MAX_FACTOR, int(round(cell_size / resolution)))
    if factor < 2:
        return None
    coarse = pooled_map_world(
        world.geometry, world.occupancy, world.layers, factor * resolution,
        determinism=world.determinism, discount=world.discount,
        occupied_threshold=world.occupied_threshold, unknown_is_free=world.unknown_is_free,
        distance_bins=world.distance_bins, moves=world.moves)
    if coarse.feature_names != world.feature_names or coarse.blocked.all():
        return None  # a model of the coarse features would not apply to the world's
    return coarse


def coarse_counts(world: MapWorld, coarse: MapWorld, counts: DemonstrationCounts,
                  ) -> DemonstrationCounts:
    """The world's counts seen on the coarse world's cells (the module's rule)."""
    cells = coarse.geometry
    cell_of = coarse.map_cells.pooling.cell_of_map()  # coarse_world pools the world's cells
    cell_of = np.where(coarse.blocked[cell_of], -1, cell_of)
    successor = move_graph(world.mdp).successor  # (S, A): where each move goes
    coarse_successor = move_graph(coarse.mdp).successor
    offsets = action_offsets(coarse.moves)
    action_by_offset = {(int(dx), int(dy)): a for a, (dx, dy) in enumerate(offsets)}
    stay = action_by_offset[(0, 0)]
    here, there = cell_of[:, None], cell_of[successor]
    dx = there % cells.width - here % cells.width
    dy = there // cells.width - here // cells.width
    lookup = np.full((3, 3), -1, dtype=np.int64)
    for (ox, oy), a in action_by_offset.items():
        lookup[oy + 1, ox + 1] = a
    near = (np.abs(dx) <= 1) & (np.abs(dy) <= 1) & (here >= 0) & (there >= 0) & (here != there)
    move_of = np.where(near, lookup[np.clip(dy, -1, 1) + 1, np.clip(dx, -1, 1) + 1], -1)
    # Kept where the coarse grid makes that move (not a diagonal past a blocked side).
    made = move_of >= 0
    rows = np.broadcast_to(here, move_of.shape)
    lands = np.zeros(move_of.shape, dtype=bool)
    lands[made] = coarse_successor[rows[made], move_of[made]] == there[made]
    move_of = np.where(lands, move_of, -1)
    return counts.coarsened(cell_of, move_of, there, coarse.n_states, coarse.mdp.n_actions,
                            stay)
