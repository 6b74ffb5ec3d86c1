"""A robot's log as a rosbag2 bag written by rosbags' own writer, as a foreign robot's bag comes.

The map and its filter masks (nav_msgs/OccupancyGrid), /tf and /tf_static (tf2_msgs/TFMessage),
odometry (nav_msgs/Odometry), a localiser's pose (geometry_msgs/PoseWithCovarianceStamped) and
goals (geometry_msgs/PoseStamped), every message in stamp order, no QoS metadata. For benches
and tests of the robot-log path (core.robotlog.simulate makes the log); no rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from lirl_ros.core.robotlog.simulate import LoggedPose, LoggedTransform, RobotLog
from lirl_ros.core.worlds.world import GridGeometry

from .builders import map_meta_data
from .typestore import OCCUPANCY_GRID, definition_and_hash, get_lirl_typestore

__all__ = ["LogTopics", "write_robot_log_bag"]

ODOMETRY = "nav_msgs/msg/Odometry"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"


@dataclass(frozen=True)
class LogTopics:
    """Which parts of one robot's log go into the bag, on which topics ("" = left out)."""

    odometry: str = ""
    localiser: str = ""
    goals: str = ""
    transforms: bool = True  # its TF on /tf and /tf_static


def _types() -> Mapping[str, type]:
    return get_lirl_typestore().types


def _time(stamp: float) -> object:
    ns = int(round(stamp * 1e9))
    return _types()["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(stamp: float, frame: str) -> object:
    return _types()["std_msgs/msg/Header"](stamp=_time(stamp), frame_id=frame)


def _pose(x: float, y: float, yaw: float) -> object:
    t = _types()
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                      w=math.cos(yaw / 2)))


def _covariance(variance: float) -> np.ndarray:
    values = np.zeros(36)
    values[0] = values[7] = variance
    values[35] = 0.01  # yaw
    return values


def odometry_message(pose: LoggedPose, child_frame: str) -> object:
    t = _types()
    twist = t["geometry_msgs/msg/TwistWithCovariance"](
        twist=t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                                           angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
        covariance=np.zeros(36))
    return t[ODOMETRY](header=_header(pose.stamp, pose.frame_id), child_frame_id=child_frame,
                       pose=t["geometry_msgs/msg/PoseWithCovariance"](
                           pose=_pose(pose.x, pose.y, pose.yaw), covariance=np.zeros(36)),
                       twist=twist)


def localiser_message(pose: LoggedPose) -> object:
    t = _types()
    return t[POSE_WITH_COVARIANCE](
        header=_header(pose.stamp, pose.frame_id),
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(pose.x, pose.y, pose.yaw),
                                                       covariance=_covariance(pose.variance)))


def goal_message(pose: LoggedPose) -> object:
    return _types()[POSE_STAMPED](header=_header(pose.stamp, pose.frame_id),
                                  pose=_pose(pose.x, pose.y, pose.yaw))


def tf_message(transforms: Sequence[LoggedTransform]) -> object:
    t = _types()
    items = [t["geometry_msgs/msg/TransformStamped"](
        header=_header(item.stamp, item.parent), child_frame_id=item.child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=float(item.x), y=float(item.y), z=0.0),
            rotation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(item.yaw / 2),
                                                       w=math.cos(item.yaw / 2))))
        for item in transforms]
    return t[TF_MESSAGE](transforms=items)


def grid_message(values: np.ndarray, geometry: GridGeometry, stamp: float,
                 frame: str = "map") -> object:
    """A nav_msgs/OccupancyGrid of int values -1..100 in row-major order."""
    info = map_meta_data(geometry.width, geometry.height, geometry.resolution, geometry.origin,
                         int(round(stamp * 1e9)))
    return _types()[OCCUPANCY_GRID](header=_header(stamp, frame), info=info,
                                    data=np.asarray(values, dtype=np.int8).ravel())


def _entries(log: RobotLog, topics: LogTopics, child_frame: str) -> list[tuple[float, str, object]]:
    entries: list[tuple[float, str, object]] = []
    if topics.odometry:
        entries += [(p.stamp, topics.odometry, odometry_message(p, child_frame))
                    for p in log.odometry]
    if topics.localiser:
        entries += [(p.stamp, topics.localiser, localiser_message(p)) for p in log.localiser]
    if topics.goals:
        entries += [(p.stamp, topics.goals, goal_message(p)) for p in log.goals]
    if topics.transforms:
        static = [item for item in log.transforms if item.static]
        if static:
            entries.append((static[0].stamp, "/tf_static", tf_message(static)))
        entries += [(item.stamp, "/tf", tf_message([item]))
                    for item in log.transforms if not item.static]
    return entries


def write_robot_log_bag(path: str | Path, grids: Mapping[str, tuple[np.ndarray, GridGeometry]],
                        robots: Sequence[tuple[RobotLog, LogTopics]], start: float,
                        child_frame: str = "base_footprint") -> Path:
    """Write the grids (topic -> values, geometry) at `start`, then the robots' logs, all in
    stamp order, with rosbags' Writer (MCAP, no QoS metadata). Returns the bag's path."""
    store = get_lirl_typestore()
    entries: list[tuple[float, str, object]] = [
        (start, topic, grid_message(values, geometry, start)) for topic, (values, geometry)
        in grids.items()]
    for log, topics in robots:
        entries += _entries(log, topics, child_frame)
    entries.sort(key=lambda entry: entry[0])
    writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    connections: dict[str, object] = {}
    try:
        for stamp, topic, message in entries:
            msgtype = type(message).__msgtype__
            if topic not in connections:
                msgdef, digest = definition_and_hash(msgtype, store)
                connections[topic] = writer.add_connection(topic, msgtype, msgdef=msgdef,
                                                           rihs01=digest)
            writer.write(connections[topic], int(round(stamp * 1e9)),
                         store.serialize_cdr(message, msgtype))
    finally:
        writer.close()
    return Path(path)
