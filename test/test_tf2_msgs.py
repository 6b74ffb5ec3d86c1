"""tf2_msgs (TFMessage, TF2Error) in the venv is wire-compatible with ROS 2 Kilted's tf2_msgs.

PyPI has no tf2_msgs wheel, so scripts/bootstrap.sh builds msg_defs/vendor/tf2_msgs/ from
upstream's definitions, unless a tf2_msgs imports already (a ROS install's, which these tests
then check instead). Compatible means: the same type names, the same definitions and RIHS01
type hashes as rosbags' Kilted typestore (what a real tf2_msgs has), the hash on the wire is
that hash, and CDR bytes decode the same way on both sides.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

import tf2_msgs  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import (  # noqa: E402
    Quaternion,
    Transform,
    TransformStamped,
    Vector3,
)
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402
from spinning import publish_until_received  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from tf2_msgs.msg import TF2Error, TFMessage  # noqa: E402

KILTED = get_typestore(Stores.ROS2_KILTED)
TYPES = {"tf2_msgs/msg/TFMessage": TFMessage, "tf2_msgs/msg/TF2Error": TF2Error}

# tf2_ros' profiles for /tf and /tf_static (the learner subscribes to both).
TF_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE
)
TF_STATIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def make_tf() -> TFMessage:
    """Two transforms with values exact in float64 (they compare equal after a round trip)."""

    def transform(parent: str, child: str, sec: int, x: float, qz: float, qw: float):
        return TransformStamped(
            header=Header(stamp=Time(sec=sec, nanosec=250_000_000), frame_id=parent),
            child_frame_id=child,
            transform=Transform(
                translation=Vector3(x=x, y=-2.5, z=0.125),
                rotation=Quaternion(x=0.0, y=0.0, z=qz, w=qw),
            ),
        )

    return TFMessage(
        transforms=[
            transform("map", "odom", 12, 1.5, 0.0, 1.0),
            transform("odom", "base_link", 13, -0.75, 0.6, 0.8),
        ]
    )


def transforms(msg) -> list[tuple]:
    """The transforms of a TFMessage, rclpy's or rosbags' (same attribute names), as tuples."""
    return [
        (
            t.header.stamp.sec,
            t.header.stamp.nanosec,
            t.header.frame_id,
            t.child_frame_id,
            (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z),
            (
                t.transform.rotation.x,
                t.transform.rotation.y,
                t.transform.rotation.z,
                t.transform.rotation.w,
            ),
        )
        for t in msg.transforms
    ]


def share_dir() -> Path:
    """share/tf2_msgs of the tf2_msgs this Python imports: <prefix>/lib/pythonX.Y/site-packages/
    tf2_msgs/__init__.py -> <prefix>/share/tf2_msgs (the venv, a colcon install, /opt/ros)."""
    return Path(tf2_msgs.__file__).resolve().parents[4] / "share" / "tf2_msgs"


@pytest.mark.parametrize("name", sorted(TYPES))
def test_definition_matches_kilted(name):
    """The installed .msg parses to Kilted's fields and constants (what the hash leaves out)."""
    text = (share_dir() / "msg" / f"{name.rsplit('/', 1)[1]}.msg").read_text()
    (parsed,) = get_types_from_msg(text, name).values()
    assert parsed == KILTED.fielddefs[name]
    assert TYPES[name].__module__.startswith("tf2_msgs.msg")
    if name.endswith("TF2Error"):
        consts = {c: v for c, _, v in KILTED.fielddefs[name][0]}
        assert consts == {c: getattr(TF2Error, c) for c in consts}
        assert consts["NO_ERROR"] == 0 and consts["TRANSFORM_ERROR"] == 6


@pytest.mark.parametrize("name", sorted(TYPES))
def test_type_hash_matches_kilted(name):
    """The RIHS01 hash in the installed type description is rosbags' Kilted hash."""
    description = json.loads((share_dir() / "msg" / f"{name.rsplit('/', 1)[1]}.json").read_text())
    own = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    assert own[name] == KILTED.hash_rihs01(name)
    # ... and so are the hashes of the types it embeds (geometry_msgs, std_msgs, ...).
    for nested, digest in own.items():
        assert digest == KILTED.hash_rihs01(nested), nested


@pytest.mark.parametrize("qos", [TF_QOS, TF_STATIC_QOS], ids=["tf", "tf_static"])
def test_publish_subscribe(rclpy_context, qos):
    """A TFMessage from one node reaches another over DDS (loopback); both ends advertise
    Kilted's type hash (the one a real tf2_msgs node offers and checks)."""
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    sent = make_tf()
    with publish_until_received(rclpy_context, sent, qos, "tf") as (received, topic, listener):
        assert isinstance(received[0], TFMessage)
        assert transforms(received[0]) == transforms(sent)
        endpoints = (listener.get_publishers_info_by_topic(topic)
                     + listener.get_subscriptions_info_by_topic(topic))
        assert len(endpoints) == 2
        for info in endpoints:
            assert info.topic_type == "tf2_msgs/msg/TFMessage"
            assert str(info.topic_type_hash) == KILTED.hash_rihs01("tf2_msgs/msg/TFMessage")


def test_cdr_both_ways_with_rosbags():
    """rclpy's CDR decodes with rosbags' Kilted typestore to the same transforms, and back."""
    sent = make_tf()
    data = serialize_message(sent)
    decoded = KILTED.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")
    assert transforms(decoded) == transforms(sent)
    # rosbags writes the same bytes rclpy does, and rclpy reads rosbags' bytes.
    again = bytes(KILTED.serialize_cdr(decoded, "tf2_msgs/msg/TFMessage"))
    assert again == data
    back = deserialize_message(again, TFMessage)
    assert transforms(back) == transforms(sent)

    error = TF2Error(error=TF2Error.LOOKUP_ERROR, error_string="no frame 'base_link'")
    decoded_error = KILTED.deserialize_cdr(serialize_message(error), "tf2_msgs/msg/TF2Error")
    assert (decoded_error.error, decoded_error.error_string) == (1, "no frame 'base_link'")
