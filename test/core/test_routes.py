"""The planner's routes against a plain reference: breadth-first search on unit costs, and
hand-priced detours."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from lirl_ros.core.engine.routes import RouteGraph, planner_cost


def bfs_steps(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> int:
    """4-connected steps between two cells, by breadth-first search."""
    height, width = free.shape
    seen, queue = {start: 0}, deque([start])
    while queue:
        y, x = queue.popleft()
        for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (y + dy, x + dx)
            if 0 <= n[0] < height and 0 <= n[1] < width and free[n] and n not in seen:
                seen[n] = seen[(y, x)] + 1
                queue.append(n)
    return seen.get(goal, -1)


def test_unit_costs_give_breadth_first_lengths_around_walls():
    rng = np.random.default_rng(0)
    free = rng.random((12, 15)) > 0.25
    free[0, 0] = free[11, 14] = True
    cost = np.where(free, 1.0, math.inf)
    graph = RouteGraph(15, 12, cost, diagonal=False)
    (route,) = graph.routes([(0, 11 * 15 + 14)])
    steps = bfs_steps(free, (0, 0), (11, 14))
    if steps < 0:
        assert route is None
    else:
        assert len(route) - 1 == steps
        assert graph.price(route) == pytest.approx(steps)
        assert np.all(free.ravel()[route])
        moves = np.abs(np.diff(route % 15)) + np.abs(np.diff(route // 15))
        assert np.all(moves == 1)


def test_diagonals_never_cut_a_wall_corner():
    free = np.ones((3, 3), bool)
    free[0, 1] = False  # the cell right of (0, 0)
    graph = RouteGraph(3, 3, np.where(free, 1.0, math.inf))
    (route,) = graph.routes([(0, 4)])  # (0, 0) to (1, 1): the diagonal passes the wall corner
    assert route.tolist() == [0, 3, 4]  # up, then right: no corner cut


def test_a_costly_zone_is_routed_around_when_that_is_cheaper():
    width, height = 9, 5
    cost = np.ones((height, width))
    cost[:4, 4] = 50.0  # an expensive band with a cheap gap in the top row
    graph = RouteGraph(width, height, cost.ravel(), diagonal=False)
    (route,) = graph.routes([(2 * width + 0, 2 * width + 8)])
    ys = route // width
    assert 4 * width + 4 in route.tolist() and ys.max() == 4
    straight = np.arange(2 * width, 2 * width + 9)
    assert graph.price(route) < graph.price(straight)


def test_blocked_cells_and_bad_costs():
    cost = planner_cost(np.array([0, 10, 99, 0]), np.array([False, False, False, True]))
    assert cost.tolist() == [1.0, 11.0, 100.0, math.inf]
    graph = RouteGraph(4, 1, cost, diagonal=False)
    assert graph.routes([(0, 3)]) == [None]
    assert math.isinf(graph.price(np.array([2, 3])))
    with pytest.raises(ValueError, match="positive"):
        RouteGraph(2, 1, np.array([0.0, 1.0]))
