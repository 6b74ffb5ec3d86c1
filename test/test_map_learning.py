"""Learning on a map from standard messages (OccupancyGrid map and layers, Path drives), through
OnlineLearner, the core path the learner node and offline replay share. No DDS."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="builds real nav_msgs messages")

from lirl_ros.core import GridGeometry, evd, sample_demonstrations  # noqa: E402
from lirl_ros.core.online.config import learner_config  # noqa: E402
from lirl_ros.core.online.learner import OnlineLearner  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.mapinput import layer_to_grid, quantised  # noqa: E402
from lirl_ros.core.worlds.world import start_distribution  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402

LAYERS = ("roughness", "preferred_lane")


def map_messages(world, frame_id: str = "map") -> tuple:
    """The map and one OccupancyGrid per layer, as a map publisher sends them."""
    grid = convert.grid_to_msg(world.occupancy, world.geometry, frame_id=frame_id)
    layers = {name: convert.grid_to_msg(layer_to_grid(world.layers[name]), world.geometry,
                                        frame_id=frame_id) for name in LAYERS}
    return grid, layers


def drives(world, count: int, proficiency: float, seed: int, frame_id: str = "map") -> list:
    """Paths a driver of this proficiency logs: sampled on the world, as noisy poses."""
    rng = np.random.default_rng(seed)
    demos = sample_demonstrations(world.mdp, world.true_reward, count, 30, proficiency, rng,
                                  start=start_distribution(world))
    return [convert.poses_to_path(world.states_to_poses(d.states, rng), frame_id=frame_id)
            for d in demos]


@pytest.fixture(scope="module")
def world():
    return quantised(generate_map(20, 20, seed=4, kind="rooms", resolution=0.5))


def learner_on(world) -> OnlineLearner:
    """A learner that has received the world's map and layers."""
    core = learner()
    grid, layers = map_messages(world)
    core.receive("map", grid)
    for name in LAYERS:
        core.receive("layer", layers[name], source=name)
    return core


def learner() -> OnlineLearner:
    return OnlineLearner(learner_config(algorithm="lirl", options={"scheme": "single"},
                                        world_source="map", feature_topics=LAYERS))


def test_the_learner_rebuilds_the_publishers_world_from_its_messages(world):
    core = learner()
    grid, layers = map_messages(world)
    assert core.receive("map", grid).world is None  # waits for its layers
    assert core.receive("layer", layers["roughness"], source="roughness").world is None
    update = core.receive("layer", layers["preferred_lane"], source="preferred_lane")
    assert update.new and core.state().world_id == world.world_id  # the same problem, by content
    np.testing.assert_array_equal(core.state().world.feature_matrix, world.feature_matrix)
    assert core.state().frame_id == "map"
    # the same map again: no new problem; another map: a new one
    assert not core.receive("map", grid).new
    other = quantised(generate_map(20, 20, seed=5, kind="rooms", resolution=0.5))
    other_grid, other_layers = map_messages(other)
    core.receive("map", other_grid)
    for name in LAYERS:
        update = core.receive("layer", other_layers[name], source=name)
    assert update.new and core.state().world_id == other.world_id


def test_drives_on_a_map_learn_a_reward_far_better_than_zero(world):
    core = learner()
    early = drives(world, 2, 1.0, seed=1)
    for path in early:  # before the map: held
        assert core.receive("path", path, source="good", proficiency=1.0).rejection is None
    # the hidden truth (for EVD only) may come before the map; it waits for its world
    truth = convert.reward_to_msg(world.true_reward, world.geometry, world.world_id, "true")
    assert core.receive("true_reward", truth).problem == ""
    grid, layers = map_messages(world)
    core.receive("map", grid)
    for name in LAYERS:
        core.receive("layer", layers[name], source=name)
    state = core.state()
    assert state.n_pending == 0 and state.n_demonstrations > 0 and state.true_reward_given
    for path in drives(world, 40, 1.0, seed=2):
        core.receive("path", path, source="good", proficiency=1.0)
    for path in drives(world, 15, -1.0, seed=3):
        core.receive("path", path, source="bad", proficiency=-1.0)
    assert core.state().n_demonstrations >= 50
    report = core.refit().report
    assert report.ok, report.message
    start = start_distribution(world)
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states), start=start)
    assert report.evd < 0.25 * zero, (report.evd, zero)


def drive_rejection(core: OnlineLearner, path: object, proficiency: float = 1.0) -> str:
    """Why a Path on topic "x" was refused."""
    return core.receive("path", path, source="x", proficiency=proficiency).rejection.reason


def test_bad_map_inputs_are_refused_with_a_reason_and_counted(world):
    core = learner()
    grid, layers = map_messages(world)
    core.receive("map", grid)
    small = convert.grid_to_msg(np.zeros(16, np.int8), GridGeometry(4, 4, 0.5))
    update = core.receive("layer", small, source="roughness")
    assert "the map is 20x20" in update.problem
    assert "not one of the layers" in core.receive("layer", small, source="elevation").problem
    for name in LAYERS:
        core.receive("layer", layers[name], source=name)
    assert core.state().world is not None
    path = drives(world, 1, 1.0, seed=6)[0]
    path.header.frame_id = "odom"
    for pose in path.poses:
        pose.header.frame_id = "odom"
    assert "frame mismatch" in drive_rejection(core, path)
    empty = convert.poses_to_path(np.zeros((0, 3)))
    assert "empty path" in drive_rejection(core, empty)
    nan = convert.poses_to_path(np.full((5, 3), math.nan))
    assert "path unusable" in drive_rejection(core, nan)
    assert core.state().path_cuts["non-finite pose"] >= 1
    mixed = drives(world, 1, 1.0, seed=7)[0]
    mixed.poses[3].header.frame_id = "odom"
    assert "unusable path" in drive_rejection(core, mixed)
    bad_level = drives(world, 1, 1.0, seed=8)[0]
    assert "bad proficiency" in drive_rejection(core, bad_level, 1.5)
    assert core.state().n_demonstrations == 0
    # the five drives and the layer that is not one of the map's, once each
    assert core.state().rejected_total == 6 and core.state().rejected["unusable layer"] == 1


def test_a_long_drive_is_cut_where_it_leaves_the_map(world):
    core = learner_on(world)
    free = np.flatnonzero(~world.blocked)
    xy = world.geometry.cell_centres(free[:1])
    row = int(free[0] // world.geometry.width)
    along = [c for c in free if c // world.geometry.width == row]
    inside = world.geometry.cell_centres(along[:6])
    outside = np.array([[-50.0, -50.0], [-51.0, -50.0]])
    poses = np.vstack([inside, outside, inside[::-1]])
    assert xy.shape == (1, 2)
    core.receive("path", convert.poses_to_path(poses), source="x", proficiency=1.0)
    assert core.state().path_cuts["off the map"] >= 1
    assert core.state().n_demonstrations >= 1  # the parts on the map are kept


def test_a_layer_of_a_new_size_before_its_map_is_kept(world):
    core = learner_on(world)
    bigger = quantised(generate_map(24, 24, seed=4, kind="rooms", resolution=0.5))
    big_grid, big_layers = map_messages(bigger)
    for name in LAYERS:  # the layers of the new map overtake it
        update = core.receive("layer", big_layers[name], source=name)
        assert "kept until a map of its geometry" in update.problem
    update = core.receive("map", big_grid)
    assert update.new and core.state().world_id == bigger.world_id


def test_a_drive_held_before_the_map_enters_the_duplicate_record(world):
    """A PathDemonstration held until the map arrives is still known when it comes again."""
    from types import SimpleNamespace

    core = learner()
    path = drives(world, 1, 1.0, seed=7)[0]
    drive = SimpleNamespace(path=path, proficiency=1.0, demonstrator_id="robot", sequence=3)
    assert core.receive("path_demonstration", drive).held and core.state().n_pending == 1
    grid, layers = map_messages(world)
    core.receive("map", grid)
    for name in LAYERS:
        core.receive("layer", layers[name], source=name)
    learned = core.state().n_demonstrations
    assert learned > 0 and core.state().n_pending == 0
    rejection = core.receive("path_demonstration", drive).rejection  # the same drive again
    assert rejection is not None and rejection.reason.startswith("duplicate")
    assert core.state().n_demonstrations == learned and core.state().rejected["duplicate"] == 1
    fresh = SimpleNamespace(path=path, proficiency=1.0, demonstrator_id="robot", sequence=4)
    assert core.receive("path_demonstration", fresh).rejection is None  # a new sequence is learned
    assert core.state().n_demonstrations > learned


def test_a_map_republished_unchanged_is_not_built_again(world):
    """map_server and latched topics resend the same map: the world built from it is reused
    (building a large MapWorld takes seconds); a changed cell builds a new one."""
    core = learner_on(world)
    built = core.state().world
    grid, layers = map_messages(world)
    again = core.receive("map", grid)
    assert again.world is built and not again.new
    assert core.receive("layer", layers["roughness"], source="roughness").world is built
    changed = layer_to_grid(world.layers["roughness"])
    changed[0] = 100 if changed[0] != 100 else 0
    update = core.receive("layer", convert.grid_to_msg(changed, world.geometry), source="roughness")
    assert update.world is not built and update.new
