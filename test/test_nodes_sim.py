"""objectworld_sim alone over DDS: its latched world and truth, and re-publishing on changes."""

from __future__ import annotations

import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from lirl_interfaces.msg import RewardGrid  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from lirl_ros.core import ObjectWorld  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.objectworld_sim import ObjectWorldSim  # noqa: E402
from lirl_ros.nodes.topics import MARKERS_TOPIC, TRUE_REWARD_TOPIC, WORLD_TOPIC  # noqa: E402


def _set(node, client: AsyncParameterClient, *parameters: Parameter) -> list:
    future = client.set_parameters(list(parameters))
    assert wait_for(future.done, 10.0), "parameter service did not answer"
    return future.result().results


def _assert_world_matches(msg, truth, size: int, colors: int, seed: int, kind: str) -> None:
    expected = ObjectWorld.generate(size, colors, seed, feature_kind=kind)
    assert msg.world_id == expected.world_id
    assert (msg.width, msg.height, msg.n_colors, msg.seed, msg.feature_kind) == (
        size, size, colors, seed, kind)
    objects = np.array([(o.x, o.y, o.inner_color, o.outer_color) for o in msg.objects])
    np.testing.assert_array_equal(objects.reshape(-1, 4), expected.objects)
    assert truth.world_id == msg.world_id and truth.source == "true"
    np.testing.assert_array_equal(np.array(truth.data), expected.true_reward.astype(np.float32))


def test_sim_latches_the_generated_world_and_republishes_on_parameter_change(rclpy_context):
    sim = ObjectWorldSim(context=rclpy_context, parameter_overrides=[
        Parameter("size", value=8), Parameter("seed", value=4), Parameter("frame_id", value="odom"),
    ])
    # Subscribed after the sim published: only TRANSIENT_LOCAL on both sides delivers it.
    probe = rclpy.create_node("probe", context=rclpy_context)
    worlds = Collector(probe, ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    truths = Collector(probe, RewardGrid, TRUE_REWARD_TOPIC, qos.LATCHED)
    markers = Collector(probe, MarkerArray, MARKERS_TOPIC, qos.LATCHED)
    client = AsyncParameterClient(probe, "objectworld_sim")
    with Spinner(rclpy_context, sim, probe, threads=2):
        first = worlds.wait(10.0)
        truth = truths.wait(10.0)
        assert first is not None and truth is not None, "latched world/truth never arrived"
        assert first.header.frame_id == "odom"
        _assert_world_matches(first, truth, 8, 2, 4, "binary")
        # the objects as markers: a DELETEALL, then an outer disc and an inner ball each
        drawn = markers.wait(10.0)
        assert drawn is not None, "latched markers never arrived"
        expected = ObjectWorld.generate(8, 2, 4)
        assert drawn.markers[0].action == Marker.DELETEALL
        assert len(drawn.markers) == 1 + 2 * len(expected.objects)
        outer = [m for m in drawn.markers if m.ns == "objects/outer"]
        assert [(m.pose.position.x, m.pose.position.y) for m in outer] == [
            (x + 0.5, y + 0.5) for x, y, _, _ in expected.objects]
        assert all(m.header.frame_id == "odom" for m in drawn.markers)

        assert client.wait_for_services(10.0)
        results = _set(probe, client, Parameter("seed", value=5))
        assert results[0].successful
        second = worlds.wait(10.0, lambda m: m.seed == 5)
        truth = truths.wait(10.0, lambda m: m.world_id == getattr(second, "world_id", None))
        assert second is not None and truth is not None
        _assert_world_matches(second, truth, 8, 2, 5, "binary")

        results = _set(probe, client, Parameter("feature_kind", value="continuous"),
                       Parameter("size", value=16))
        assert all(r.successful for r in results)
        third = worlds.wait(10.0, lambda m: m.width == 16 and m.feature_kind == "continuous")
        truth = truths.wait(10.0, lambda m: m.world_id == getattr(third, "world_id", None))
        assert third is not None and truth is not None
        _assert_world_matches(third, truth, 16, 2, 5, "continuous")

        # Bad values are refused with a reason, and no world goes out for them.
        count = len(worlds)
        for bad in (Parameter("size", value=1), Parameter("discount", value=1.0),
                    Parameter("feature_kind", value="pixels"), Parameter("colors", value=1)):
            (result,) = _set(probe, client, bad)
            assert not result.successful and result.reason, bad.name
        time.sleep(0.3)
        assert len(worlds) == count
        assert sim.get_parameter("size").value == 16
        assert sim.get_parameter("discount").value == 0.9


def test_sim_refuses_bad_overrides_at_start(rclpy_context):
    with pytest.raises(Exception, match="discount"):
        ObjectWorldSim(context=rclpy_context, parameter_overrides=[
            Parameter("discount", value=1.0)])
