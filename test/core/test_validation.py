"""Held-out drives judge a cost map without a true reward (core.worlds.validation) and the
learner's holdout draw (core.online.holdout)."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core.engine.goals import move_graph
from lirl_ros.core.online.holdout import Holdout
from lirl_ros.core.robotlog.simulate import drive_routes
from lirl_ros.core.worlds.validation import (
    HeldOutDrive,
    judge_held_out,
    random_pairs,
    route_regret,
    routes_on,
)
from lirl_ros.core.worlds.zones import zoned_map


@pytest.fixture(scope="module")
def world():
    return zoned_map(48, 32, seed=3, resolution=0.25)


def held_out(world, proficiency: float, count: int, seed: int) -> list[HeldOutDrive]:
    rng = np.random.default_rng(seed)
    held = []
    for cells in drive_routes(world, proficiency, count, rng):
        conversion = world.path_to_demonstrations(world.geometry.cell_centres(cells))
        successor = move_graph(world.mdp).successor
        held += [HeldOutDrive.of(s, a, int(successor[s[-1], a[-1]]), proficiency, -1)
                 for s, a in conversion.demonstrations]
    return held


def test_the_true_cost_map_routes_as_the_drivers_did_and_a_flat_one_does_not(world) -> None:
    held = held_out(world, 1.0, 12, 0) + held_out(world, -1.0, 4, 1)
    truth = world.true_reward
    exact = judge_held_out(world, truth, held, truth=truth)
    flat = judge_held_out(world, np.zeros(world.n_states), held, truth=truth)
    assert exact.held_out == len(held) and exact.drives == sum(
        h.demonstration.proficiency > 0 for h in held)
    assert exact.regret == pytest.approx(1.0)  # the drivers' own planner on their own cost
    assert exact.agreement > 0.9 and 0.95 < exact.length_ratio < 1.05
    assert flat.regret > 1.0 and flat.agreement < exact.agreement
    assert exact.nll_per_step < flat.nll_per_step  # the truth explains them better
    assert set(exact.as_dict()) == {"held_out", "route_judged", "agreement", "length_ratio",
                                    "nll_per_step", "regret_ratio"}
    assert "within 1 cell" in exact.summary()


def test_route_regret_is_one_on_the_truth_and_more_on_a_flat_map(world) -> None:
    hidden = routes_on(world, world.true_reward)
    pairs = random_pairs(world, 10, np.random.default_rng(2), hidden)
    assert len(pairs) == 10
    assert route_regret(world, world.true_reward, hidden, pairs)[0] == pytest.approx(1.0)
    assert route_regret(world, np.zeros(world.n_states), hidden, pairs)[0] > 1.0


def test_nothing_to_judge_is_an_error(world) -> None:
    with pytest.raises(ValueError, match="no held-out drives"):
        judge_held_out(world, world.true_reward, [])


def test_the_holdout_draw_is_per_drive_from_the_seed(world) -> None:
    pieces = [(np.array([0, 1]), np.array([2, 2]))]
    draws = []
    for _ in range(2):
        holdout = Holdout(0.3, seed=5)
        draws.append([holdout.takes(world, pieces, 1.0) for _ in range(400)])
    assert draws[0] == draws[1]  # the same drives, run after run (live and offline alike)
    assert 0.22 < np.mean(draws[0]) < 0.38
    assert len(holdout.kept) == sum(draws[1])
    none = Holdout(0.0, seed=5)
    assert not any(none.takes(world, pieces, 1.0) for _ in range(50)) and none.drives == 50


def test_the_regret_prices_the_routes_judged_and_plans_them_once(world, monkeypatch) -> None:
    """With a truth, the held-out routes are priced as planned: one graph on the learned cost
    map and one on the truth, not the learned one built and routed again."""
    from lirl_ros.core.worlds import validation

    held = held_out(world, 1.0, 6, 4)
    reward = np.zeros(world.n_states)
    expected = judge_held_out(world, reward, held, truth=world.true_reward)
    built = []
    monkeypatch.setattr(validation, "routes_on",
                        lambda w, r, free=None: built.append(r) or routes_on(w, r, free))
    report = validation.judge_held_out(world, reward, held, truth=world.true_reward)
    assert len(built) == 2 and report.as_dict() == expected.as_dict()
    ends = [(int(c[0]), int(c[-1])) for c in report.judged]
    hidden = routes_on(world, world.true_reward)
    assert report.regret == pytest.approx(route_regret(world, reward, hidden, ends)[0])


def test_route_agreement_is_the_chebyshev_neighbourhood_of_the_route() -> None:
    from scipy import ndimage

    from lirl_ros.core.worlds.validation import AGREEMENT_CELLS, _near_share

    rng = np.random.default_rng(5)
    width, height = 9, 7
    for _ in range(50):
        route = rng.choice(width * height, rng.integers(1, 6), replace=False)
        cells = rng.integers(0, width * height, 20)
        on = np.zeros((height, width), bool)
        on.flat[route] = True
        near = ndimage.binary_dilation(on, np.ones((3, 3), bool),
                                       iterations=AGREEMENT_CELLS).ravel()
        assert _near_share(cells, route, width, height) == pytest.approx(np.mean(near[cells]))


def test_the_taut_length_on_the_drives_box_is_the_whole_maps(world) -> None:
    from lirl_ros.core.engine.routes import RouteGraph
    from lirl_ros.core.worlds.validation import OFF_DRIVE_COST, _length, _taut_length

    g = world.geometry
    for drive in held_out(world, 1.0, 8, 6):
        cells = drive.cells
        cost = np.where(world.blocked, np.inf, OFF_DRIVE_COST)
        cost[cells] = 1.0
        (route,) = RouteGraph(g.width, g.height, cost).routes([(int(cells[0]),
                                                                int(cells[-1]))])
        assert _taut_length(cells, world) == pytest.approx(_length(route, g.width))
        # a drive along the map's edge: the box is clipped to the map
        edge = np.arange(g.width)
        assert _taut_length(edge, world) <= _length(edge, g.width)


def test_random_pairs_are_connected_without_a_route_per_candidate(world, monkeypatch) -> None:
    hidden = routes_on(world, world.true_reward)
    cut = world.blocked.copy().reshape(world.geometry.height, world.geometry.width)
    cut[:, world.geometry.width // 2] = True  # a wall across the map: two halves
    wall = np.where(cut.ravel(), np.inf, 1.0)
    from lirl_ros.core.engine.routes import RouteGraph

    halves = RouteGraph(world.geometry.width, world.geometry.height, wall)
    expected = random_pairs(world, 12, np.random.default_rng(7), halves)
    assert all(r is not None for r in halves.routes(expected)) and len(expected) == 12

    def planned(pairs):
        raise AssertionError("a Dijkstra per candidate pair")

    monkeypatch.setattr(halves, "routes", planned)
    monkeypatch.setattr(hidden, "routes", planned)
    assert random_pairs(world, 12, np.random.default_rng(7), halves) == expected
    assert len(random_pairs(world, 5, np.random.default_rng(8), hidden)) == 5
