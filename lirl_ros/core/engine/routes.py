"""Routes on a grid as a planner finds them: the cheapest way between two cells under a cost.

A cost map is judged by what a planner does with it, so benches and validation route on it the
way a grid planner does: Dijkstra over the free cells, 8-connected by default (a diagonal step
only where both cells beside it are free, so no corner of a wall is cut), a step costing its
length times the mean of the two cells' costs. The same rule prices any route (a driver's own),
so routes compare under one cost.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

__all__ = ["RouteGraph", "planner_cost"]

#: Added to every free cell's planner cost, so a route is never free (a planner's neutral cost).
NEUTRAL_COST = 1.0


def planner_cost(costmap: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """A planner's cell cost from cost-map values (0..99 as export writes them): neutral plus
    the value; blocked cells inf."""
    values = np.asarray(costmap, dtype=np.float64)
    return np.where(np.asarray(blocked, bool), math.inf, NEUTRAL_COST + values)


class RouteGraph:
    """The free cells of a width x height grid (row-major, y * width + x) under a cell cost."""

    def __init__(self, width: int, height: int, cost: np.ndarray, diagonal: bool = True) -> None:
        cost = np.asarray(cost, dtype=np.float64).ravel()
        if cost.shape != (width * height,):
            raise ValueError(f"cost must have {width * height} cells, got {cost.shape}")
        if np.any(cost <= 0) or np.any(np.isnan(cost)):
            raise ValueError("cell costs must be positive (inf for blocked cells)")
        self.width, self.height, self.cost = int(width), int(height), cost
        free = np.isfinite(cost).reshape(height, width)
        rows, cols, weights = [], [], []
        steps = [(1, 0), (0, 1)] + ([(1, 1), (1, -1)] if diagonal else [])
        for dx, dy in steps:
            both = _shifted_pair(free, dx, dy)
            if dx and dy:  # no corner cutting: the two cells beside the diagonal are free
                both &= _shifted_pair(free, dx, 0) & _shifted_pair(free, 0, dy)
            y, x = np.nonzero(both)
            a = y * width + x
            b = (y + dy) * width + (x + dx)
            w = math.hypot(dx, dy) * 0.5 * (cost[a] + cost[b])
            rows += [a, b]
            cols += [b, a]
            weights += [w, w]
        n = width * height
        self.graph = sp.csr_matrix((np.concatenate(weights), (np.concatenate(rows),
                                                              np.concatenate(cols))), shape=(n, n))

    def routes(self, pairs: list[tuple[int, int]]) -> list[np.ndarray | None]:
        """The cheapest route (cells, start to goal) for each (start, goal); None where the
        goal cannot be reached. One Dijkstra per distinct start."""
        starts = sorted({int(s) for s, _ in pairs})
        if not starts:
            return []
        _, previous = dijkstra(self.graph, indices=starts, return_predecessors=True)
        row = {s: i for i, s in enumerate(starts)}
        out: list[np.ndarray | None] = []
        for start, goal in pairs:
            out.append(_walk_back(previous[row[int(start)]], int(start), int(goal)))
        return out

    def price(self, cells: np.ndarray) -> float:
        """What a route of cells costs under this graph's rule (inf through a blocked cell);
        steps between cells that are not neighbours are priced as straight lines."""
        cells = np.asarray(cells, dtype=np.int64)
        if cells.size < 2:
            return 0.0
        x, y = cells % self.width, cells // self.width
        length = np.hypot(np.diff(x), np.diff(y))
        return float(np.sum(length * 0.5 * (self.cost[cells[:-1]] + self.cost[cells[1:]])))


def _shifted_pair(free: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """Where a cell (y, x) and its neighbour (y + dy, x + dx) are both free (dx >= 0; False
    where the neighbour is off the grid)."""
    height, width = free.shape
    y0, y1 = max(0, -dy), height - max(0, dy)
    out = np.zeros_like(free)
    out[y0:y1, : width - dx] = free[y0:y1, : width - dx] & free[y0 + dy : y1 + dy, dx:]
    return out


def _walk_back(previous: np.ndarray, start: int, goal: int) -> np.ndarray | None:
    if goal != start and previous[goal] < 0:
        return None
    path = [goal]
    while path[-1] != start:
        path.append(int(previous[path[-1]]))
    return np.asarray(path[::-1], dtype=np.int64)
