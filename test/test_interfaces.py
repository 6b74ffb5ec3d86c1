"""The lirl_interfaces message package (msg_defs/): generated types, CDR, DDS round trips."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from builtin_interfaces.msg import Time  # noqa: E402
from lirl_interfaces.msg import (  # noqa: E402
    Demonstration,
    LearnerStatus,
    ObjectPlacement,
    ObjectWorld,
    RewardGrid,
)
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from spinning import publish_until_received, spin_until, unique_topic  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE
)
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def _header(frame: str = "objectworld") -> Header:
    return Header(stamp=Time(sec=12, nanosec=345), frame_id=frame)


def make_demonstration() -> Demonstration:
    return Demonstration(
        header=_header(),
        demonstrator_id="expert",
        world_id="world-0",
        sequence=7,
        proficiency=-1.0,
        states=[0, 1, 33, 65],
        actions=[2, 1, 1, 0],
    )


def make_world() -> ObjectWorld:
    return ObjectWorld(
        header=_header(),
        world_id="world-0",
        width=32,
        height=32,
        n_colors=2,
        determinism=0.7,
        discount=0.9,
        seed=-3,
        feature_kind="binary",
        objects=[
            ObjectPlacement(x=3, y=4, inner_color=1, outer_color=2),
            ObjectPlacement(x=31, y=0, inner_color=2, outer_color=1),
        ],
    )


def make_reward() -> RewardGrid:
    # Values exactly representable in float32, so they compare equal after the round trip.
    return RewardGrid(
        header=_header(),
        world_id="world-0",
        source="lirl",
        width=2,
        height=2,
        data=[5.0, -10.0, 0.0, 0.25],
        variance=[0.5, 0.5, 1.0, 2.0],
        n_demonstrations=16,
    )


def make_status() -> LearnerStatus:
    return LearnerStatus(
        header=_header(),
        world_id="world-0",
        algorithm="lirl",
        demonstrations_total=3,
        proficiencies=[-1.0, 1.0],
        demonstrations_per_proficiency=[1, 2],
        rejected_total=1,
        last_rejection="states and actions differ in length",
        refits=2,
        has_evd=False,
        evd=math.nan,
        evd_soft=math.nan,
        fit_seconds=0.5,
        iterations=40,
        objective=-123.5,
        converged=True,
        message="ok",
    )


def fields(msg) -> dict:
    """A message as plain Python values (arrays as lists, nested messages recursively)."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            value = fields(value)
        elif isinstance(value, list | tuple):
            value = [fields(v) if hasattr(v, "get_fields_and_field_types") else v for v in value]
        elif hasattr(value, "tolist"):  # array.array, numpy arrays
            value = value.tolist()
        out[name] = value
    return out


def same(a, b) -> bool:
    """Field-wise equality that treats NaN as equal to NaN."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


MESSAGES = [make_demonstration, make_world, make_reward, make_status]


def test_message_fields():
    demo = make_demonstration()
    assert list(demo.states) == [0, 1, 33, 65]
    assert list(demo.actions) == [2, 1, 1, 0]
    assert demo.proficiency == -1.0
    world = make_world()
    assert [(o.x, o.y, o.inner_color, o.outer_color) for o in world.objects] == [
        (3, 4, 1, 2),
        (31, 0, 2, 1),
    ]
    # Kilted's generated classes check field types and ranges only when asked to
    # (check_fields=True or ROS_PYTHON_CHECK_FIELDS=1); by default anything is stored.
    with pytest.raises(AssertionError):
        ObjectPlacement(inner_color=300, check_fields=True)  # uint8
    assert Demonstration.__module__.startswith("lirl_interfaces.msg")


@pytest.mark.parametrize("factory", MESSAGES, ids=lambda f: f.__name__[5:])
def test_cdr_round_trip(factory):
    msg = factory()
    data = serialize_message(msg)
    back = deserialize_message(data, type(msg))
    assert same(fields(back), fields(msg))


@pytest.mark.parametrize("factory", MESSAGES, ids=lambda f: f.__name__[5:])
def test_publish_subscribe_round_trip(rclpy_context, factory):
    """A message goes out through DDS (Fast DDS on loopback) and comes back unchanged."""
    sent = factory()
    with publish_until_received(rclpy_context, sent, RELIABLE, "roundtrip") as (received, _, _):
        assert isinstance(received[0], type(sent))
        assert same(fields(received[0]), fields(sent))


def test_latched_world_reaches_late_subscriber(rclpy_context):
    """TRANSIENT_LOCAL on both sides: a subscriber created after the publish still gets it."""
    topic = unique_topic("world")
    sent = make_world()
    received = []

    sim = rclpy.create_node("lirl_test_sim", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    late = None
    try:
        sim.create_publisher(ObjectWorld, topic, LATCHED).publish(sent)
        late = rclpy.create_node("lirl_test_late", context=rclpy_context)
        late.create_subscription(ObjectWorld, topic, received.append, LATCHED)
        executor.add_node(sim)
        executor.add_node(late)
        assert spin_until(executor, lambda: received), "latched message not delivered"
        assert same(fields(received[0]), fields(sent))
        assert len(received) == 1
    finally:
        executor.shutdown()
        sim.destroy_node()
        if late is not None:
            late.destroy_node()


TALKER = """
import sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from lirl_interfaces.msg import Demonstration

rclpy.init()  # domain from ROS_DOMAIN_ID, discovery range from the environment
node = rclpy.create_node("lirl_test_process_talker")
pub = node.create_publisher(Demonstration, sys.argv[1], QoSProfile(
    depth=10, reliability=ReliabilityPolicy.RELIABLE))
deadline = time.monotonic() + 30
while time.monotonic() < deadline:
    pub.publish(Demonstration(demonstrator_id="other-process", proficiency=0.5,
                              states=[4, 5], actions=[1, 2]))
    time.sleep(0.05)
"""


def test_round_trip_between_processes(rclpy_context, ros_domain_id):
    """Discovery and delivery across processes on loopback, on the test's own domain."""
    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain_id)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    topic = unique_topic("demos")
    received = []
    listener = rclpy.create_node("lirl_test_process_listener", context=rclpy_context)
    listener.create_subscription(Demonstration, topic, received.append, RELIABLE)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(listener)
    talker = subprocess.Popen([sys.executable, "-c", TALKER, topic])
    try:
        assert spin_until(executor, lambda: received, timeout=20), "nothing from the talker"
        msg = received[0]
        assert (msg.demonstrator_id, msg.proficiency) == ("other-process", 0.5)
        assert (list(msg.states), list(msg.actions)) == ([4, 5], [1, 2])
    finally:
        talker.kill()
        talker.wait(timeout=10)
        executor.shutdown()
        listener.destroy_node()
