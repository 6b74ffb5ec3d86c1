"""The world seam in the core: a world that is not an objectworld (a corridor GridWorld) meets
the World protocol, starts EVD from its free cells and goes through OnlineLearner unchanged."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from corridor import corridor, demonstration_messages

from lirl_ros.core import GridGeometry, GridWorld, ObjectWorld, World, evd
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.worlds.world import check_world, start_distribution


def test_both_world_kinds_meet_the_protocol():
    world = corridor()
    objectworld = ObjectWorld.generate(8, 2, 1)
    for w in (world, objectworld):
        assert isinstance(w, World)
        check_world(w)
        assert w.geometry.n_cells == w.n_states == w.mdp.n_states
        assert len(w.feature_names) == w.feature_matrix.shape[1]
    assert objectworld.feature_names[:2] == ("outer 1 < 1", "outer 1 < 2")
    assert objectworld.with_features("continuous").feature_names[0] == "distance to outer 1"


def test_evd_starts_from_the_free_cells_only():
    world = corridor()
    blocked = np.arange(12) >= 10
    start = start_distribution(GridWorld("w", world.geometry, world.mdp, world.feature_matrix,
                                         blocked=blocked))
    assert start[10:].sum() == 0 and start[:10] == pytest.approx(np.full(10, 0.1))
    zero = np.zeros(12)
    assert evd(world.mdp, world.true_reward, zero, start=start) != pytest.approx(
        evd(world.mdp, world.true_reward, zero))
    assert evd(world.mdp, world.true_reward, world.true_reward, start=start) == pytest.approx(
        0.0, abs=1e-9)


def test_a_world_whose_parts_disagree_is_refused():
    good = corridor()
    with pytest.raises(ValueError, match="cells"):
        GridWorld("bad", GridGeometry(5, 2), good.mdp, good.feature_matrix)
    with pytest.raises(ValueError, match="feature names"):
        GridWorld("bad", good.geometry, good.mdp, good.feature_matrix, ("only one",))
    with pytest.raises(ValueError, match="true reward"):
        GridWorld("bad", good.geometry, good.mdp, good.feature_matrix, (), np.zeros(3))
    with pytest.raises(ValueError, match="blocked"):
        GridWorld("bad", good.geometry, good.mdp, good.feature_matrix, blocked=np.ones(12, bool))
    with pytest.raises(ValueError, match="resolution"):
        GridGeometry(3, 3, resolution=0.0)


def test_geometry_places_cell_centres_with_the_origin_pose():
    geometry = GridGeometry(4, 3, 0.5, (2.0, -1.0, np.pi / 2))
    centres = geometry.cell_centres([0, 5])
    # cell (0, 0): local (0.25, 0.25) turned a quarter: (-0.25, 0.25), then shifted
    np.testing.assert_allclose(centres[0], [2.0 - 0.25, -1.0 + 0.25])
    # cell (1, 1): local (0.75, 0.75)
    np.testing.assert_allclose(centres[1], [2.0 - 0.75, -1.0 + 0.75])


def test_online_learner_learns_in_a_corridor_from_messages():
    world = corridor()
    learner = OnlineLearner(learner_config(algorithm="lirl", options={"scheme": "single"}))
    early = demonstration_messages(world, 3, 1.0, seed=1)
    for msg in early:  # before any world: held, judged once it arrives
        assert learner.receive("demonstration", msg).rejection is None
    assert learner.state().n_pending == 3 and learner.state().n_demonstrations == 0
    assert learner.set_world(world)
    assert learner.state().n_pending == 0 and learner.state().n_demonstrations == 3
    for msg in demonstration_messages(world, 20, 1.0, seed=2):
        assert learner.receive("demonstration", msg).rejection is None
    for msg in demonstration_messages(world, 8, -1.0, seed=3):
        assert learner.receive("demonstration", msg).rejection is None
    wrong = demonstration_messages(world, 1, 1.0, seed=4)[0]
    wrong.world_id = "another"
    assert "world mismatch" in learner.receive("demonstration", wrong).rejection.reason
    broken = SimpleNamespace(states=None)  # no fields at all: counted, never raised
    assert "unusable message" in learner.receive("demonstration", broken).rejection.reason
    report = learner.refit().report
    assert report.ok and report.n_demonstrations == 31
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states))
    assert zero > 1.0 and report.evd < 0.1 * zero
    assert learner.state().rejected_total == 2
