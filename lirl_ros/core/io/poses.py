"""Pose and transform messages in: a robot's odometry, localiser poses, goals and /tf.

The message type is the topic's (a bag's metadata or the live graph say it), never guessed from
the fields. Works on rclpy and rosbags-decoded messages alike (attribute access only).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from lirl_ros.core.io.messages import MAX_ID_LENGTH
from lirl_ros.core.robotlog.transforms import Transform

__all__ = [
    "MAX_FRAME_ID",
    "MAX_TRANSFORMS",
    "ODOMETRY",
    "POSE",
    "POSE_TYPES",
    "POSE_WITH_COVARIANCE",
    "ReceivedPose",
    "ReceivedTransform",
    "pose_from_msg",
    "stamp_seconds",
    "transforms_from_msg",
]

ODOMETRY = "nav_msgs/msg/Odometry"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE = "geometry_msgs/msg/PoseStamped"
#: The pose stream types a learner takes; only a localiser's covariance says it is lost
#: (odometry's covariance grows without bound by design, so it is not read).
POSE_TYPES = (ODOMETRY, POSE_WITH_COVARIANCE, POSE)
#: Longest frame id kept; a longer one is refused rather than stored or logged (the one
#: limit of every id a message carries).
MAX_FRAME_ID = MAX_ID_LENGTH
#: Most transforms one TFMessage may carry.
MAX_TRANSFORMS = 10_000


class ReceivedPose(NamedTuple):
    """A pose message's content: when, in which frame, where, and how sure (m; 0 = not said)."""

    stamp: float
    frame_id: str
    position: np.ndarray  # (3,)
    rotation: np.ndarray  # (4,) x, y, z, w
    position_std: float


class ReceivedTransform(NamedTuple):
    parent: str
    child: str
    stamp: float
    transform: Transform


def stamp_seconds(stamp: Any) -> float:
    """A builtin_interfaces/Time as seconds."""
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def _frame(name: Any, what: str) -> str:
    text = str(name)
    if len(text) > MAX_FRAME_ID:
        raise ValueError(f"{what} frame id is longer than {MAX_FRAME_ID} characters")
    return text


def _position_std(covariance: Any) -> float:
    """The largest standard deviation of the x, y block of a 6 x 6 row-major covariance."""
    values = np.asarray(covariance, dtype=np.float64)
    if values.size != 36:
        raise ValueError(f"covariance must have 36 values, got {values.size}")
    block = values.reshape(6, 6)[:2, :2]
    if not np.all(np.isfinite(block)):
        raise ValueError("covariance has a NaN or infinite value")
    largest = float(np.linalg.eigvalsh((block + block.T) / 2.0)[-1])
    return math.sqrt(max(largest, 0.0))


def pose_from_msg(msg: Any, type_name: str) -> ReceivedPose:
    """The pose of an Odometry, PoseWithCovarianceStamped or PoseStamped message; ValueError
    for another type, a NaN pose, a bad quaternion or covariance, an overlong frame id."""
    if type_name not in POSE_TYPES:
        raise ValueError(f"{type_name} is not a pose stream type ({', '.join(POSE_TYPES)})")
    pose = msg.pose.pose if type_name != POSE else msg.pose
    std = _position_std(msg.pose.covariance) if type_name == POSE_WITH_COVARIANCE else 0.0
    p, q = pose.position, pose.orientation
    checked = Transform.checked((float(p.x), float(p.y), float(p.z)),
                                (float(q.x), float(q.y), float(q.z), float(q.w)))
    stamp = stamp_seconds(msg.header.stamp)
    return ReceivedPose(stamp, _frame(msg.header.frame_id, "pose"), checked.translation,
                        checked.rotation, std)


def transforms_from_msg(msg: Any) -> tuple[list[ReceivedTransform], list[str]]:
    """The transforms of a tf2_msgs/TFMessage, and why each refused one was refused."""
    items = msg.transforms
    if len(items) > MAX_TRANSFORMS:
        raise ValueError(f"TF message of {len(items)} transforms is more than {MAX_TRANSFORMS}")
    good: list[ReceivedTransform] = []
    refused: list[str] = []
    for item in items:
        try:
            t, q = item.transform.translation, item.transform.rotation
            transform = Transform.checked((float(t.x), float(t.y), float(t.z)),
                                          (float(q.x), float(q.y), float(q.z), float(q.w)))
            good.append(ReceivedTransform(_frame(item.header.frame_id, "parent"),
                                          _frame(item.child_frame_id, "child"),
                                          stamp_seconds(item.header.stamp), transform))
        except (ValueError, TypeError, AttributeError) as error:
            refused.append(f"transform refused: {error}")
    return good, refused
