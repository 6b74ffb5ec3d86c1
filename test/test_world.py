"""The world seam: a world that is not an objectworld goes through the learner, replay's loop and
the reward plot unchanged (no ROS for the core parts)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lirl_ros.core import (
    MDP,
    GridGeometry,
    GridWorld,
    ObjectWorld,
    World,
    evd,
    sample_demonstrations,
)
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.worlds.world import check_world, start_distribution


def corridor(length: int = 12, goal: int = 9) -> GridWorld:
    """A 1 x length corridor: actions stay, right, left (walls keep you in place), a goal cell.

    Features: one-hot cell and distance to the goal, so the reward is learnable from them.
    """
    cells = np.arange(length)
    outcome = np.column_stack([cells, np.minimum(cells + 1, length - 1),
                               np.maximum(cells - 1, 0)])
    successors = np.broadcast_to(outcome[:, None, :], (length, 3, 3)).copy()
    probabilities = np.full((length, 3, 3), 0.05)
    probabilities[:, np.arange(3), np.arange(3)] = 0.9
    mdp = MDP(successors, probabilities, 0.9)
    distance = np.abs(cells - goal).astype(np.float64)
    features = np.column_stack([np.eye(length), distance / length])
    names = tuple(f"at {i}" for i in range(length)) + ("distance to goal",)
    truth = np.where(cells == goal, 5.0, -0.2 * distance)
    return GridWorld("corridor-12", GridGeometry(length, 1, 0.25, (1.0, 2.0, 0.0)), mdp,
                     features, names, truth)


def demonstration_messages(world: GridWorld, count: int, proficiency: float, seed: int) -> list:
    """Demonstration messages as any reader decodes them (attributes only)."""
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 8, proficiency, seed)
    return [
        SimpleNamespace(states=d.states.astype(np.int32), actions=d.actions.astype(np.int32),
                        proficiency=proficiency, world_id=world.world_id,
                        demonstrator_id=f"corridor-driver-{seed}", sequence=i)
        for i, d in enumerate(demos)
    ]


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
    learner = OnlineLearner(algorithm="lirl", options={"scheme": "single"})
    early = demonstration_messages(world, 3, 1.0, seed=1)
    for msg in early:  # before any world: held, judged once it arrives
        assert learner.receive_demonstration(msg) is None
    assert learner.n_pending == 3 and learner.n_demonstrations == 0
    assert learner.set_world(world)
    assert learner.n_pending == 0 and learner.n_demonstrations == 3
    for msg in demonstration_messages(world, 20, 1.0, seed=2):
        assert learner.receive_demonstration(msg) is None
    for msg in demonstration_messages(world, 8, -1.0, seed=3):
        assert learner.receive_demonstration(msg) is None
    wrong = demonstration_messages(world, 1, 1.0, seed=4)[0]
    wrong.world_id = "another"
    assert "world mismatch" in learner.receive_demonstration(wrong).reason
    broken = SimpleNamespace(states=None)  # no fields at all: counted, never raised
    assert "unusable message" in learner.receive_demonstration(broken).reason
    report = learner.refit()
    assert report.ok and report.n_demonstrations == 31
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states))
    assert zero > 1.0 and report.evd < 0.1 * zero
    assert learner.rejected_total == 2


def test_replay_loop_and_reward_plot_take_any_world(tmp_path):
    pytest.importorskip("rclpy", reason="runs import the node layer's topic names")
    pytest.importorskip("matplotlib")
    from lirl_ros.runs import plots
    from lirl_ros.runs.replay_offline import OfflineOptions, OfflineResult, ReplayLoop

    world = corridor()
    result = OfflineResult(tmp_path / "none")
    rows = []
    loop = ReplayLoop(OfflineOptions(options={"scheme": "single"}, refit_every=8), result,
                      rows.append)
    assert loop.learner.set_world(world)
    for msg in demonstration_messages(world, 16, 1.0, seed=5):
        loop.demonstration(msg)
    loop.finish_world()
    assert [r.demonstrations for r in rows] == [1, 2, 4, 8, 16] and all(r.ok for r in rows)
    assert result.world_id == "corridor-12" and result.reward.shape == (12,)
    assert result.by_proficiency == {1.0: 16}
    figure = plots.plot_reward_comparison(result.reward, world.true_reward, world,
                                          [(np.array([0, 1, 2]), 1.0)])
    path = plots.save(figure, tmp_path / "corridor.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = figure.axes[0].images[0].get_array()
    assert image.shape == (1, 12)  # drawn on the world's own grid, height x width
    # A world with blocked cells: they are drawn over, and EVD starts only from free cells.
    walled = GridWorld("walled", world.geometry, world.mdp, world.feature_matrix,
                       world.feature_names, world.true_reward, blocked=np.arange(12) < 2)
    figure = plots.plot_reward_comparison(result.reward, world.true_reward, walled)
    learned = figure.axes[0].images[0].get_array()
    assert learned.mask[0, :2].all() and not learned.mask[0, 2:].any()
    assert len(figure.axes[0].images) == 2  # the reward and the blocked overlay
