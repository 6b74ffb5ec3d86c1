"""core.online.requests: where the next demonstrations should start (GP variance along the
soft-optimal visits, spread apart, a random share), planned cold or warm from the last plan."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core import GridGeometry, ObjectWorld
from lirl_ros.core.engine.mdp import WarmSoftSolver
from lirl_ros.core.online.requests import (
    RequestPlanner,
    pick_spread,
    plan_requests,
    score_starts,
    visit_scores,
)
from lirl_ros.core.worlds.world import GridWorld


def _grid(size: int, blocked: np.ndarray | None = None) -> GridWorld:
    world = ObjectWorld.generate(size, 2, 0)
    return GridWorld("grid", GridGeometry(size, size), world.mdp, world.feature_matrix,
                     world.feature_names, world.true_reward, blocked)


def test_a_region_never_visited_gets_the_requests():
    # The model knows the left half (low variance) and nothing of the right (high variance):
    # every request lies in the right half, for the visit and the start policy alike.
    size = 12
    world = _grid(size)
    xs = np.arange(size * size) % size
    variance = np.where(xs >= size // 2, 4.0, 0.05)
    reward = np.zeros(size * size)
    for policy in ("visit", "start"):
        plan = plan_requests(world, reward, variance, 4, policy, spread=2, seed=1)
        assert len(plan) == 4 and plan.policy == policy
        assert np.all(plan.cells % size >= size // 2), (policy, plan.cells)
        assert np.all(np.diff(plan.scores) <= 0)


def test_visit_scores_look_ahead_where_the_policy_goes():
    # Uncertainty at one far cell: the visit score ranks the starts that lead there (reward
    # draws the policy to it) above equally certain starts elsewhere; start alone does not.
    size = 10
    world = _grid(size)
    target = 5 * size + 8
    variance = np.full(size * size, 0.01)
    variance[target] = 10.0
    reward = np.full(size * size, -1.0)
    reward[target] = 5.0
    scores = score_starts(world.mdp, reward, variance, "visit")
    near, far = target - 2, 5 * size + 1
    assert scores[near] > scores[far]
    start = score_starts(world.mdp, reward, variance, "start")
    assert start[near] == start[far]


def test_visit_scores_are_the_occupancy_solves_all_at_once():
    world = _grid(6)
    rng = np.random.default_rng(0)
    reward, variance = rng.normal(size=36), rng.random(36)
    policy = world.mdp.solve_soft(reward).policy
    scores = visit_scores(world.mdp, policy, variance)
    occupancy = world.mdp.occupancy(policy, np.eye(36))  # S x S right-hand sides
    np.testing.assert_allclose(scores, occupancy.T @ variance, rtol=1e-9)
    horizon = visit_scores(world.mdp, policy, variance, horizon=200)
    np.testing.assert_allclose(horizon, scores, rtol=1e-6)


def test_no_request_in_a_blocked_cell():
    size = 8
    blocked = np.zeros(size * size, dtype=bool)
    blocked[: size * size // 2] = True  # the lower half is walls...
    world = _grid(size, blocked)
    variance = np.where(blocked, 100.0, 1.0)  # ...where the variance is highest
    for policy in ("visit", "start", "random"):
        plan = plan_requests(world, np.zeros(size * size), variance, 10, policy, seed=3)
        assert len(plan) == 10 and not blocked[plan.cells].any(), policy
        assert np.isfinite(plan.scores).all()


def test_the_spread_keeps_requests_apart_and_runs_out_gracefully():
    geometry = GridGeometry(10, 10)
    scores = np.zeros(100)
    scores[44] = 10.0
    scores[45] = scores[54] = 9.0  # neighbours of the best cell
    scores[90] = 1.0
    cells = pick_spread(scores, geometry, 2, spread=3)
    assert list(cells) == [44, 90]
    xs, ys = cells % 10, cells // 10
    for k in (5, 20):
        cells = pick_spread(scores, geometry, k, spread=3)
        assert len(set(cells.tolist())) == k
    few = np.full(4, -np.inf)
    few[[0, 3]] = 1.0
    assert sorted(pick_spread(few, GridGeometry(2, 2), 3, spread=5).tolist()) == [0, 3]
    assert xs.size == 2 and ys.size == 2


def test_plans_are_deterministic_given_the_seed_and_fall_back_without_a_variance():
    world = _grid(8)
    variance = np.ones(64)  # all ties: the seed decides
    a = plan_requests(world, np.zeros(64), variance, 4, "start", seed=5)
    b = plan_requests(world, np.zeros(64), variance, 4, "start", seed=5)
    c = plan_requests(world, np.zeros(64), variance, 4, "start", seed=6)
    assert a.cells.tolist() == b.cells.tolist() != c.cells.tolist()
    fallback = plan_requests(world, None, None, 4, "visit")
    assert fallback.policy == "random" and "variance" in fallback.note and len(fallback) == 4
    with pytest.raises(ValueError, match="policy"):
        plan_requests(world, None, variance, 4, "nonsense")


def test_a_planner_warm_starts_from_its_last_plan_and_agrees_with_cold_plans():
    # A sequence of nearby rewards (refits): the warm planner's solver keeps its values between
    # plans and every plan matches the cold plan of the same arguments.
    world = _grid(10)
    rng = np.random.default_rng(2)
    reward, variance = rng.normal(size=100), rng.random(100) + 0.1
    planner = RequestPlanner(world)
    for step in range(4):
        reward = reward + 0.2 * rng.normal(size=100)
        warm = planner.plan(reward, variance, 4, "visit", seed=step)
        cold = plan_requests(world, reward, variance, 4, "visit", seed=step)
        assert warm.cells.tolist() == cold.cells.tolist()
        np.testing.assert_allclose(warm.scores, cold.scores, rtol=1e-7)
        assert planner.solver is not None and planner.solver.v is not None
    cold_scores = score_starts(world.mdp, reward, variance, "visit")
    np.testing.assert_allclose(planner.solver.solve(reward).v,
                               world.mdp.solve_soft(reward).v, atol=1e-7)
    assert RequestPlanner(world, warm=False).solver is None
    with pytest.raises(ValueError, match="another MDP"):
        score_starts(world.mdp, reward, variance, "visit", solver=WarmSoftSolver(_grid(4).mdp))
    assert np.isfinite(cold_scores).all()


def test_a_random_share_of_requests_is_drawn_uniformly_apart_from_the_scored_ones():
    size = 12
    blocked = np.zeros(size * size, dtype=bool)
    blocked[:size] = True  # the bottom row is walls
    world = _grid(size, blocked)
    xs = np.arange(size * size) % size
    variance = np.where(xs >= size // 2, 4.0, 0.05)  # every scored pick lies in the right half
    reward = np.zeros(size * size)
    left = 0
    for seed in range(10):
        plan = plan_requests(world, reward, variance, 4, "visit", seed=seed, random_share=0.5)
        again = plan_requests(world, reward, variance, 4, "visit", seed=seed, random_share=0.5)
        assert plan.cells.tolist() == again.cells.tolist() and plan.uniform == 2
        assert np.all(xs[plan.cells[:2]] >= size // 2) and not blocked[plan.cells].any()
        assert len(set(plan.cells.tolist())) == 4
        gx, gy = plan.cells % size, plan.cells // size
        for drawn in (2, 3):  # outside the spread of the scored picks (the grid has room)
            assert np.all(np.maximum(abs(gx[:2] - gx[drawn]), abs(gy[:2] - gy[drawn])) >= 3)
        left += int(np.sum(xs[plan.cells[2:]] < size // 2))
    assert left > 0  # 20 uniform draws all in the right half: about 1e-6 by chance
    assert plan_requests(world, reward, variance, 4, "random", random_share=0.5).uniform == 0
    with pytest.raises(ValueError, match="random_share"):
        plan_requests(world, reward, variance, 4, "visit", random_share=1.5)
