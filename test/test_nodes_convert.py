"""Message <-> core conversions (no DDS): ids, round trips, map scaling, paths."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_ros.core import ObjectWorld  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402


def test_world_id_is_deterministic_and_changes_with_any_input():
    world = ObjectWorld.generate(8, 2, 3)
    again = ObjectWorld.generate(8, 2, 3)
    base = convert.core_world_id(world, "binary")
    assert base == convert.core_world_id(again, "binary")
    assert base.startswith("ow8c2s3-")
    assert convert.core_world_id(world, "continuous") != base
    assert convert.core_world_id(ObjectWorld.generate(8, 2, 4), "binary") != base
    assert convert.core_world_id(ObjectWorld.generate(8, 2, 3, determinism=0.8), "binary") != base
    assert convert.core_world_id(ObjectWorld.generate(8, 2, 3, discount=0.95), "binary") != base
    moved = world.objects.copy()
    moved[0, 0] = (moved[0, 0] + 1) % 8
    same_seed = ObjectWorld(8, 2, moved, 0.7, 0.9, 3)
    assert convert.core_world_id(same_seed, "binary") != base


def test_world_message_round_trip_rebuilds_the_same_problem():
    world = ObjectWorld.generate(16, 3, 7, determinism=0.8, discount=0.85)
    msg = convert.world_to_msg(world, "continuous", frame_id="odom")
    assert (msg.width, msg.height, msg.n_colors, msg.seed) == (16, 16, 3, 7)
    assert msg.header.frame_id == "odom"
    assert len(msg.objects) == len(world.objects) > 0
    rebuilt, kind, world_id = convert.world_from_msg(msg)
    assert kind == "continuous" and world_id == msg.world_id
    np.testing.assert_array_equal(rebuilt.objects, world.objects)
    np.testing.assert_array_equal(rebuilt.true_reward, world.true_reward)
    np.testing.assert_array_equal(rebuilt.features("continuous"), world.features("continuous"))
    assert (rebuilt.determinism, rebuilt.discount) == (0.8, 0.85)
    msg.world_id = ""
    assert convert.world_from_msg(msg)[2] == world_id  # filled in deterministically


def test_hand_made_world_without_seed_round_trips():
    world = ObjectWorld(4, 2, np.array([[1, 2, 1, 2]]), 0.7, 0.9, None)
    msg = convert.world_to_msg(world)
    assert msg.seed == convert.NO_SEED
    assert convert.world_from_msg(msg)[0].seed is None


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [("width", 9, "square"), ("feature_kind", "pixels", "feature_kind"), ("discount", 1.0, "discount")],
)
def test_unusable_world_messages_are_refused(field, value, match):
    msg = convert.world_to_msg(ObjectWorld.generate(8, 2, 0))
    setattr(msg, field, value)
    with pytest.raises(ValueError, match=match):
        convert.world_from_msg(msg)


def test_reward_grid_round_trip_and_size_check():
    reward = np.linspace(-10.0, 5.0, 64)
    msg = convert.reward_to_msg(reward, 8, "w", "lirl", variance=np.full(64, 0.5),
                                n_demonstrations=12)
    assert (msg.width, msg.height, msg.source, msg.n_demonstrations) == (8, 8, "lirl", 12)
    np.testing.assert_allclose(convert.reward_from_msg(msg), reward, rtol=1e-6)
    assert len(msg.variance) == 64
    assert len(convert.reward_to_msg(reward, 8, "w", "true").variance) == 0
    with pytest.raises(ValueError):
        convert.reward_to_msg(reward, 9, "w", "true")
    msg.width = 9
    with pytest.raises(ValueError):
        convert.reward_from_msg(msg)


def test_occupancy_grid_scales_min_to_0_and_max_to_99_row_major():
    reward = np.zeros(16)
    reward[1 * 4 + 3] = 5.0  # x = 3, y = 1
    reward[2 * 4 + 0] = -10.0  # x = 0, y = 2
    grid = convert.occupancy_grid(reward, 4, frame_id="map", resolution=0.5)
    data = np.array(grid.data)
    assert grid.info.width == grid.info.height == 4
    assert grid.info.resolution == 0.5
    assert data[1 * 4 + 3] == 99 and data[2 * 4 + 0] == 0
    assert data.min() >= 0 and data.max() <= 99
    assert data[0] == round(99 * 10 / 15)
    flat = np.array(convert.occupancy_grid(np.full(16, 2.0), 4).data)
    assert np.all(flat == 50)


def test_path_goes_through_cell_centres():
    path = convert.path_msg(np.array([0, 1, 9]), 8, frame_id="map")
    xy = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
    assert xy == [(0.5, 0.5), (1.5, 0.5), (1.5, 1.5)]
    assert path.header.frame_id == "map"


def test_demonstration_round_trip_keeps_values():
    msg = convert.demonstration_to_msg(np.array([3, 4, 5]), np.array([2, 2, 0]), -0.5, "w",
                                       "expert", 7)
    states, actions, proficiency, world_id = convert.demonstration_from_msg(msg)
    assert states.tolist() == [3, 4, 5] and actions.tolist() == [2, 2, 0]
    assert (proficiency, world_id, msg.sequence, msg.demonstrator_id) == (-0.5, "w", 7, "expert")
    empty = convert.demonstration_to_msg(np.array([], dtype=int), np.array([], dtype=int), 1.0,
                                         "w", "x", 0)
    assert convert.demonstration_from_msg(empty)[0].size == 0
