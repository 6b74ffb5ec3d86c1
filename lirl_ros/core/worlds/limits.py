"""How large a world may be: the one home of the size limits every builder and receiver applies
(docs/architecture.md, "Input limits" says why each is what it is)."""

from __future__ import annotations

__all__ = ["MAX_GRID_CELLS", "MAX_LEARNER_MAP_CELLS", "MAX_OBJECTWORLD_SIDE"]

#: Largest objectworld side built or received (the simulator's own limit).
MAX_OBJECTWORLD_SIDE = 128
#: Largest grid a receiver decodes unless told otherwise, in cells.
MAX_GRID_CELLS = 1_000_000
#: Largest map the learner builds a world from by default, in cells.
MAX_LEARNER_MAP_CELLS = 250_000
