"""Message <-> core conversions (no DDS): ids, round trips, map scaling, paths.

Builders are lirl_ros.nodes.convert; the way back is lirl_ros.core.io.messages, the converters the
learner node and offline replay share.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_ros.core import (  # noqa: E402
    GridGeometry,
    ObjectWorld,  # noqa: E402
)
from lirl_ros.core.io import messages
from lirl_ros.core.worlds.objectworld import NO_SEED  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402


def test_world_id_is_deterministic_and_changes_with_any_input():
    world = ObjectWorld.generate(8, 2, 3)
    again = ObjectWorld.generate(8, 2, 3)
    base = world.world_id
    assert base == again.world_id
    assert base.startswith("ow8c2s3-")
    assert world.with_features("continuous").world_id != base
    assert ObjectWorld.generate(8, 2, 4).world_id != base
    assert ObjectWorld.generate(8, 2, 3, determinism=0.8).world_id != base
    assert ObjectWorld.generate(8, 2, 3, discount=0.95).world_id != base
    moved = world.objects.copy()
    moved[0, 0] = (moved[0, 0] + 1) % 8
    same_seed = ObjectWorld(8, 2, moved, 0.7, 0.9, 3)
    assert same_seed.world_id != base
    assert ObjectWorld(8, 2, moved, 0.7, 0.9, 3, world_id="mine").world_id == "mine"


def test_world_message_round_trip_rebuilds_the_same_problem():
    world = ObjectWorld.generate(16, 3, 7, determinism=0.8, discount=0.85,
                                 feature_kind="continuous")
    msg = convert.world_to_msg(world, frame_id="odom")
    assert (msg.width, msg.height, msg.n_colors, msg.seed) == (16, 16, 3, 7)
    assert msg.header.frame_id == "odom"
    assert len(msg.objects) == len(world.objects) > 0
    rebuilt = messages.world_from_msg(msg)
    world_id = rebuilt.world_id
    assert rebuilt.feature_kind == "continuous" and world_id == msg.world_id == world.world_id
    np.testing.assert_array_equal(rebuilt.feature_matrix, world.features("continuous"))
    np.testing.assert_array_equal(rebuilt.objects, world.objects)
    np.testing.assert_array_equal(rebuilt.true_reward, world.true_reward)
    np.testing.assert_array_equal(rebuilt.features("continuous"), world.features("continuous"))
    assert (rebuilt.determinism, rebuilt.discount) == (0.8, 0.85)
    msg.world_id = ""
    assert messages.world_from_msg(msg).world_id == world_id  # filled in deterministically
    msg.world_id = "recorded elsewhere"
    assert messages.world_from_msg(msg).world_id == "recorded elsewhere"  # a given id is kept


def test_hand_made_world_without_seed_round_trips():
    world = ObjectWorld(4, 2, np.array([[1, 2, 1, 2]]), 0.7, 0.9, None)
    msg = convert.world_to_msg(world)
    assert msg.seed == NO_SEED
    assert messages.world_from_msg(msg).seed is None


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [("width", 9, "square"), ("feature_kind", "pixels", "feature_kind"), ("discount", 1.0, "discount")],
)
def test_unusable_world_messages_are_refused(field, value, match):
    msg = convert.world_to_msg(ObjectWorld.generate(8, 2, 0))
    setattr(msg, field, value)
    with pytest.raises(ValueError, match=match):
        messages.world_from_msg(msg)


def test_reward_grid_round_trip_and_size_check():
    reward = np.linspace(-10.0, 5.0, 64)
    grid = GridGeometry(8, 8)
    msg = convert.reward_to_msg(reward, grid, "w", "lirl", variance=np.full(64, 0.5),
                                n_demonstrations=12)
    assert (msg.width, msg.height, msg.source, msg.n_demonstrations) == (8, 8, "lirl", 12)
    received = messages.reward_from_msg(msg)
    np.testing.assert_allclose(received.reward, reward, rtol=1e-6)
    assert (received.world_id, received.source) == ("w", "lirl")
    assert len(msg.variance) == 64
    assert len(convert.reward_to_msg(reward, grid, "w", "true").variance) == 0
    with pytest.raises(ValueError):
        convert.reward_to_msg(reward, GridGeometry(9, 9), "w", "true")
    wide = convert.reward_to_msg(np.arange(6.0), GridGeometry(3, 2), "w", "true")
    assert (wide.width, wide.height) == (3, 2)
    msg.width = 9
    with pytest.raises(ValueError):
        messages.reward_from_msg(msg)


def test_occupancy_grid_has_a_fixed_clipped_scale_row_major():
    reward = np.zeros(16)
    reward[1 * 4 + 3] = 5.0  # x = 3, y = 1
    reward[2 * 4 + 0] = -10.0  # x = 0, y = 2
    geometry = GridGeometry(4, 4, resolution=0.5, origin=(1.0, -2.0, np.pi / 2))
    grid = convert.occupancy_grid(reward, geometry, frame_id="map")
    data = np.array(grid.data)
    assert grid.info.width == grid.info.height == 4
    assert grid.info.resolution == 0.5
    origin = grid.info.origin
    assert (origin.position.x, origin.position.y) == (1.0, -2.0)
    assert origin.orientation.z == pytest.approx(np.sqrt(0.5))
    assert origin.orientation.w == pytest.approx(np.sqrt(0.5))
    assert data[1 * 4 + 3] == 99 and data[2 * 4 + 0] == 0
    assert data.min() >= 0 and data.max() <= 99
    assert data[0] == round(99 * 10 / 15)
    # the same reward scaled twice gives the same cells (no min-max per message)
    half = np.array(convert.occupancy_grid(reward / 2, geometry).data)
    assert half[1 * 4 + 3] == round(99 * 12.5 / 15) and half[2 * 4 + 0] == round(99 * 5 / 15)
    flat = np.array(convert.occupancy_grid(np.full(16, 2.0), GridGeometry(4, 4)).data)
    assert np.all(flat == round(99 * 12 / 15))
    # outside the range: clipped; a custom range; blocked cells -1
    wide = np.array(convert.occupancy_grid(np.array([-50.0, 50.0, 0.0, 1.0]), GridGeometry(2, 2),
                                           low=0.0, high=1.0, blocked=np.array([0, 0, 1, 0],
                                                                              bool)).data)
    assert wide.tolist() == [0, 99, -1, 99]
    with pytest.raises(ValueError):
        convert.occupancy_grid(reward, geometry, low=1.0, high=1.0)


def test_path_goes_through_cell_centres():
    path = convert.path_msg(np.array([0, 1, 9]), GridGeometry(8, 8), frame_id="map")
    xy = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
    assert xy == [(0.5, 0.5), (1.5, 0.5), (1.5, 1.5)]
    assert path.header.frame_id == "map"
    # On a rotated, offset map the centres follow the origin pose (a quarter turn here).
    turned = convert.path_msg(np.array([1]), GridGeometry(8, 8, 2.0, (10.0, 0.0, np.pi / 2)))
    position = turned.poses[0].pose.position
    assert (position.x, position.y) == pytest.approx((10.0 - 1.0, 3.0))


def test_demonstration_round_trip_keeps_values():
    msg = convert.demonstration_to_msg(np.array([3, 4, 5]), np.array([2, 2, 0]), -0.5, "w",
                                       "expert", 7)
    received = messages.demonstration_from_msg(msg)
    assert received.states.tolist() == [3, 4, 5] and received.actions.tolist() == [2, 2, 0]
    assert (received.proficiency, received.world_id, received.sequence,
            received.demonstrator_id) == (-0.5, "w", 7, "expert")
    empty = convert.demonstration_to_msg(np.array([], dtype=int), np.array([], dtype=int), 1.0,
                                         "w", "x", 0)
    assert messages.demonstration_from_msg(empty).states.size == 0
