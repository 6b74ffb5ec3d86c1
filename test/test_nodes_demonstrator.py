"""demonstrator alone over DDS: valid demonstrations of its proficiency for the received world."""

from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402

from lirl_ros.core import ObjectWorld  # noqa: E402
from lirl_ros.core.worlds.objectworld import ACTION_OFFSETS  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.demonstrator import Demonstrator  # noqa: E402
from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, PATH_TOPIC, WORLD_TOPIC  # noqa: E402


def _assert_valid(msg: DemonstrationMsg, world: ObjectWorld, world_id: str, length: int) -> None:
    states, actions = np.array(msg.states), np.array(msg.actions)
    assert msg.world_id == world_id
    assert len(states) == len(actions) == length
    assert states.min() >= 0 and states.max() < world.n_states
    assert actions.min() >= 0 and actions.max() < len(ACTION_OFFSETS)
    # Each successor is some action's outcome from the previous state (slips included).
    for s, s_next in zip(states[:-1], states[1:]):
        assert s_next in set(world.mdp.successors[s].ravel().tolist()), (s, s_next)


def test_demonstrator_samples_the_received_world_and_restarts_on_a_new_one(rclpy_context):
    world = ObjectWorld.generate(8, 2, 1)
    world_msg = convert.world_to_msg(world)
    probe = rclpy.create_node("probe", context=rclpy_context)
    world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    world_pub.publish(world_msg)  # before the demonstrator exists: latched
    demos = Collector(probe, DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                      qos.DEMONSTRATIONS_SUBSCRIBER)
    paths = Collector(probe, Path, PATH_TOPIC, qos.VIEWER)
    node = Demonstrator("inverted", -1.0, context=rclpy_context, parameter_overrides=[
        Parameter("rate", value=200.0), Parameter("count", value=40),
        Parameter("length", value=6), Parameter("seed", value=3), Parameter("id", value="inv"),
    ])
    with Spinner(rclpy_context, probe, node, threads=2):
        received = demos.wait_count(40, 20.0)
        assert len(received) == 40
        assert wait_for(lambda: len(paths) >= 40, 10.0)
        for i, msg in enumerate(received):
            _assert_valid(msg, world, world_msg.world_id, 6)
            assert msg.proficiency == -1.0 and msg.demonstrator_id == "inv"
            assert msg.sequence == i
        path = paths.messages[0]
        xy = [(p.pose.position.x, p.pose.position.y) for p in path.poses]
        states = np.array(received[0].states)
        assert xy == [(s % 8 + 0.5, s // 8 + 0.5) for s in states]
        # count reached: nothing more in this world
        assert node.finished
        assert not wait_for(lambda: len(demos) > 40, 0.3)

        # A new world restarts the sequence (and the count) there.
        other = ObjectWorld.generate(16, 2, 2)
        other_msg = convert.world_to_msg(other)
        world_pub.publish(other_msg)
        assert demos.wait(10.0, lambda m: m.world_id == other_msg.world_id) is not None
        fresh = [m for m in demos.wait_count(80, 20.0) if m.world_id == other_msg.world_id]
        assert len(fresh) == 40
        assert [m.sequence for m in fresh] == list(range(40))
        for msg in fresh:
            _assert_valid(msg, other, other_msg.world_id, 6)


def test_proficiency_shapes_behaviour_and_parameters_apply_live(rclpy_context):
    """The expert collects more true reward than the inverted one, in the same world."""
    world = ObjectWorld.generate(8, 2, 0)
    world_msg = convert.world_to_msg(world)
    probe = rclpy.create_node("probe", context=rclpy_context)
    world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    demos = Collector(probe, DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                      qos.DEMONSTRATIONS_SUBSCRIBER)
    expert = Demonstrator("expert", 1.0, context=rclpy_context, parameter_overrides=[
        Parameter("rate", value=300.0), Parameter("count", value=100), Parameter("seed", value=1)])
    inverted = Demonstrator("inverted", -1.0, context=rclpy_context, parameter_overrides=[
        Parameter("rate", value=300.0), Parameter("count", value=100), Parameter("seed", value=2)])
    with Spinner(rclpy_context, probe, expert, inverted, threads=2):
        # the world only once both publishers have matched the probe: demonstrations are
        # volatile, so what a demonstrator sends before that match is not the probe's to count
        assert wait_for(lambda: all(d._demo_pub.get_subscription_count() >= 1
                                    for d in (expert, inverted)), 10.0)
        world_pub.publish(world_msg)
        received = demos.wait_count(200, 20.0)
        assert len(received) == 200

        def mean_reward(name: str) -> float:
            rows = [np.array(m.states) for m in received if m.demonstrator_id == name]
            assert len(rows) == 100 and all(len(r) == 8 for r in rows)
            return float(np.mean([world.true_reward[r[1:]].mean() for r in rows]))

        assert mean_reward("expert") > mean_reward("inverted") + 1.0
        assert {m.proficiency for m in received} == {1.0, -1.0}

        # A live change of proficiency (and count) applies to what comes next.
        assert expert.set_parameters([Parameter("proficiency", value=0.5),
                                      Parameter("count", value=120)])[0].successful
        more = demos.wait(10.0, lambda m: m.demonstrator_id == "expert" and m.sequence >= 100)
        assert more is not None and more.proficiency == 0.5
        bad = expert.set_parameters([Parameter("proficiency", value=1.5)])[0]
        assert not bad.successful and expert.get_parameter("proficiency").value == 0.5
