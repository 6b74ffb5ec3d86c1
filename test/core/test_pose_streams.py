"""Pose messages in, through TF, into drives in the map frame; holds and drops are counted."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest

from lirl_ros.core.io.poses import (
    ODOMETRY,
    POSE,
    POSE_WITH_COVARIANCE,
    pose_from_msg,
    transforms_from_msg,
)
from lirl_ros.core.robotlog.drives import DriveCutter, DriveRules
from lirl_ros.core.robotlog.stream import PoseStream
from lirl_ros.core.robotlog.transforms import TransformBuffer


def stamp(t: float) -> NS:
    return NS(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


def odometry(t: float, x: float, y: float, frame: str = "odom") -> NS:
    pose = NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    return NS(header=NS(stamp=stamp(t), frame_id=frame), child_frame_id="base_footprint",
              pose=NS(pose=pose, covariance=[0.0] * 36))


def amcl(t: float, x: float, y: float, var: float = 0.01) -> NS:
    cov = [0.0] * 36
    cov[0], cov[7] = var, var / 4
    pose = NS(position=NS(x=x, y=y, z=0.0), orientation=NS(x=0.0, y=0.0, z=0.0, w=1.0))
    return NS(header=NS(stamp=stamp(t), frame_id="map"), pose=NS(pose=pose, covariance=cov))


def tf(t: float, parent: str, child: str, x: float, y: float, yaw: float = 0.0) -> NS:
    item = NS(header=NS(stamp=stamp(t), frame_id=parent), child_frame_id=child,
              transform=NS(translation=NS(x=x, y=y, z=0.0),
                           rotation=NS(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
    return NS(transforms=[item])


def add_tf(buffer: TransformBuffer, msg: NS) -> None:
    good, refused = transforms_from_msg(msg)
    assert not refused
    for item in good:
        assert buffer.add(item.parent, item.child, item.stamp, item.transform) is None


def test_odometry_waits_for_its_transform_and_arrives_in_the_map_frame():
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), 0.25))
    add_tf(buffer, tf(0.0, "map", "odom", 10.0, 5.0, math.pi / 2))
    drives = []
    for i in range(61):  # 3 s at 20 Hz, 0.5 m/s along odom's x
        t = i / 20
        drives += stream.pose(pose_from_msg(odometry(t, 0.5 * t, 0.0), ODOMETRY))
        if i % 10 == 9:  # the localiser's map -> odom, every half second, after the poses
            add_tf(buffer, tf(t, "map", "odom", 10.0, 5.0, math.pi / 2))
            drives += stream.release()
    assert stream.held <= 10
    drives += stream.finish()
    assert len(drives) == 1 and drives[0].end_reason == "end of log"
    # odom's x is the map's y (a quarter turn), shifted by (10, 5)
    np.testing.assert_allclose(drives[0].positions[0], [10.0, 5.0], atol=1e-9)
    np.testing.assert_allclose(drives[0].positions[-1], [10.0, 5.0 + 0.5 * 2.95], atol=1e-9)
    assert stream.dropped["no transform"] == 1  # the last pose: its transform never came


def test_poses_that_never_get_a_transform_are_dropped_and_the_wait_is_bounded():
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), 0.25), max_held=50,
                        max_hold_seconds=1.0)
    for i in range(200):
        stream.pose(pose_from_msg(odometry(i / 20, i / 40, 0.0), ODOMETRY))
    assert stream.held <= 21  # 1 s of log time behind the newest pose
    assert stream.dropped["no transform"] == 200 - stream.held
    assert stream.finish() == [] and stream.dropped["no transform"] == 200


def test_a_localiser_in_the_map_frame_needs_no_tf_and_a_lost_one_cuts():
    stream = PoseStream("/map", TransformBuffer(), DriveCutter(DriveRules(max_pose_std=0.5), 0.25))
    drives = []
    for i in range(20):
        drives += stream.pose(pose_from_msg(amcl(i * 0.5, i * 0.2, 0.0), POSE_WITH_COVARIANCE))
    for i in range(20, 25):
        drives += stream.pose(pose_from_msg(amcl(i * 0.5, i * 0.2, 0.0, var=1.0),
                                            POSE_WITH_COVARIANCE))
    assert [d.end_reason for d in drives] == ["lost localisation"]
    assert drives[0].positions[-1][0] == pytest.approx(19 * 0.2)


def test_goals_end_drives_in_the_map_frame():
    stream = PoseStream("map", TransformBuffer(), DriveCutter(DriveRules(), 0.25))
    drives = []
    for i in range(20):
        drives += stream.pose(pose_from_msg(amcl(i * 0.1, i * 0.1, 0.0), POSE_WITH_COVARIANCE))
    goal = NS(header=NS(stamp=stamp(2.0), frame_id="map"),
              pose=NS(position=NS(x=4.0, y=1.0, z=0.0), orientation=NS(x=0, y=0, z=0, w=1.0)))
    drives += stream.goal(pose_from_msg(goal, POSE))
    for i in range(20, 40):
        drives += stream.pose(pose_from_msg(amcl(i * 0.1, i * 0.1, 0.0), POSE_WITH_COVARIANCE))
    drives += stream.finish()
    assert [(d.end_reason, d.goal) for d in drives] == [("goal", None), ("end of log", (4.0, 1.0))]


def test_a_goal_heard_while_poses_wait_for_their_transform_cuts_behind_them():
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), 0.25))
    add_tf(buffer, tf(0.0, "map", "odom", 0.0, 0.0))
    drives = []
    for i in range(41):  # 2 s at 20 Hz, 1 m/s; map -> odom comes only at the end
        drives += stream.pose(pose_from_msg(odometry(i / 20, i / 20, 0.0), ODOMETRY))
    goal = NS(header=NS(stamp=stamp(1.0), frame_id="map"),
              pose=NS(position=NS(x=4.0, y=1.0, z=0.0), orientation=NS(x=0, y=0, z=0, w=1.0)))
    drives += stream.goal(pose_from_msg(goal, POSE))
    assert drives == [] and stream.held == 41  # the goal waits behind the poses before it
    add_tf(buffer, tf(2.0, "map", "odom", 0.0, 0.0))
    drives += stream.release() + stream.finish()
    assert [(d.end_reason, d.goal) for d in drives] == [("goal", None), ("end of log", (4.0, 1.0))]
    assert drives[0].end == pytest.approx(1.0) and drives[0].positions[-1][0] == pytest.approx(1.0)
    assert drives[1].positions[-1][0] == pytest.approx(2.0)


def test_unstamped_or_flooding_goals_while_poses_wait_are_bounded_and_cut_where_heard():
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), 0.25), max_held=60)
    add_tf(buffer, tf(100.0, "map", "odom", 0.0, 0.0))
    drives = []
    for i in range(41):  # from t = 100 s; map -> odom comes only at the end
        drives += stream.pose(pose_from_msg(odometry(100 + i / 20, i / 20, 0.0), ODOMETRY))
    unstamped = NS(header=NS(stamp=stamp(0.0), frame_id="map"),
                   pose=NS(position=NS(x=4.0, y=1.0, z=0.0), orientation=NS(x=0, y=0, z=0, w=1)))
    drives += stream.goal(pose_from_msg(unstamped, POSE))
    assert stream.held == 41  # behind the 40 held poses: given when it was heard
    add_tf(buffer, tf(102.0, "map", "odom", 0.0, 0.0))
    drives += stream.release()
    assert [d.end_reason for d in drives] == ["goal"]
    assert drives[0].positions[-1][0] == pytest.approx(2.0)  # the whole drive, uncut before
    stream.pose(pose_from_msg(odometry(105.0, 2.0, 0.0), ODOMETRY))  # waits for its tf
    most = 0
    for _ in range(200):  # a flood of goals behind it: the queue stays bounded
        stream.goal(pose_from_msg(unstamped, POSE))
        most = max(most, stream.held)
    assert most == 60 and stream.dropped["no transform"] == 1  # the oldest, the pose, went


def test_hostile_pose_and_tf_messages_are_refused_with_reasons():
    with pytest.raises(ValueError, match="not a pose stream type"):
        pose_from_msg(odometry(0, 0, 0), "nav_msgs/msg/Path")
    with pytest.raises(ValueError, match="NaN"):
        pose_from_msg(odometry(0, math.nan, 0), ODOMETRY)
    bad = amcl(0, 0, 0)
    bad.pose.covariance[7] = math.nan
    with pytest.raises(ValueError, match="covariance"):
        pose_from_msg(bad, POSE_WITH_COVARIANCE)
    with pytest.raises(ValueError, match="frame id"):
        pose_from_msg(odometry(0, 0, 0, frame="x" * 10_000), ODOMETRY)
    skew = tf(0, "map", "odom", 0, 0)
    skew.transforms[0].transform.rotation = NS(x=0.0, y=0.0, z=0.0, w=3.0)
    good, refused = transforms_from_msg(skew)
    assert good == [] and "not normalised" in refused[0]
