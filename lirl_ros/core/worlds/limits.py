"""How large a world may be: the one home of the size limits every builder and receiver applies
(docs/architecture.md, "Input limits" says why each is what it is)."""

from __future__ import annotations

__all__ = [
    "MAX_GRID_CELLS",
    "MAX_LEARNER_MAP_CELLS",
    "MAX_MAP_SIDE",
    "MAX_OBJECTWORLD_COLORS",
    "MAX_OBJECTWORLD_SIDE",
    "MAX_UNION_STATES",
    "MAX_UNION_WORLDS",
    "MAX_WORLD_FILE_OBJECTWORLD_SIDE",
    "MIN_MAP_SIDE",
]

#: Largest objectworld side built or received (the simulator's own limit).
MAX_OBJECTWORLD_SIDE = 128
#: Most object colours an objectworld is built or received with (2C features grow with C).
MAX_OBJECTWORLD_COLORS = 16
#: Largest objectworld side `lirl world objectworld` writes to a WORLD file for offline fits
#: (65,536 states); larger than the live limit, which guards a running learner.
MAX_WORLD_FILE_OBJECTWORLD_SIDE = 256
#: Smallest side generate_map builds, and the largest a map simulator (map_sim, lirl session
#: --map) takes; a generated map also stays within MAX_GRID_CELLS.
MIN_MAP_SIDE, MAX_MAP_SIDE = 8, 2048
#: Largest grid a receiver decodes (and a generated map has) unless told otherwise, in cells:
#: a map of MAX_MAP_SIDE a side (a warehouse at 3 cm is 1006 x 1674); building one is the
#: learner's max_map_cells' call.
MAX_GRID_CELLS = MAX_MAP_SIDE**2
#: Largest map the learner builds a world from by default, in cells.
MAX_LEARNER_MAP_CELLS = 250_000
#: Most worlds one joint fit learns from (core.worlds.union; `lirl replay BAG [BAG ...]
#: --offline`): each is kept, with its demonstrations, until the fit.
MAX_UNION_WORLDS = 32
#: Most states of one joint fit's worlds together: what a receiver decodes as one grid.
MAX_UNION_STATES = MAX_GRID_CELLS
