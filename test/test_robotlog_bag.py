"""A robot's log written with rosbags' own writer reads back, through BagReader and the core's
pose decoders, into the drives the robot drove."""

from __future__ import annotations

import numpy as np

from lirl_ros.bags import BagReader
from lirl_ros.bags.robotlog import LogTopics, write_robot_log_bag
from lirl_ros.core.io.poses import pose_from_msg, transforms_from_msg
from lirl_ros.core.robotlog.drives import DriveCutter, DriveRules
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes
from lirl_ros.core.robotlog.stream import PoseStream
from lirl_ros.core.robotlog.transforms import TransformBuffer
from lirl_ros.core.worlds.mapinput import layer_to_grid
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, SPEED_LAYER, zoned_map


def test_a_logged_bag_reads_back_into_the_drives(tmp_path):
    world = zoned_map(60, 40, seed=5)
    rng = np.random.default_rng(2)
    routes = drive_routes(world, 1.0, 5, rng)
    log = RobotLogger().log(world, routes, rng)
    grids = {"/map": (world.occupancy, world.geometry),
             "/keepout_filter_mask": (layer_to_grid(world.layers[KEEPOUT_LAYER]), world.geometry),
             "/speed_filter_mask": (layer_to_grid(world.layers[SPEED_LAYER]), world.geometry)}
    bag = write_robot_log_bag(tmp_path / "robot", grids,
                              [(log, LogTopics(odometry="/odom", goals="/goal_pose"))], 999.0)
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), 0.25))
    drives, types = [], {}
    with BagReader(bag) as reader:
        types = {topic: summary.msgtype for topic, summary in reader.topics().items()}
        assert not any(summary.qos for summary in reader.topics().values())  # foreign bag
        for message in reader.messages():
            if message.topic in ("/tf", "/tf_static"):
                good, refused = transforms_from_msg(message.msg)
                assert not refused
                for item in good:
                    buffer.add(item.parent, item.child, item.stamp, item.transform,
                               static=message.topic == "/tf_static")
                drives += stream.release()
            elif message.topic == "/odom":
                drives += stream.pose(pose_from_msg(message.msg, types["/odom"]))
            elif message.topic == "/goal_pose":
                drives += stream.goal(pose_from_msg(message.msg, types["/goal_pose"]))
    drives += stream.finish()
    assert len(drives) == len(routes)
    for drive, route in zip(drives, routes):
        end = world.geometry.cell_centres(route[-1:])[0]
        assert np.linalg.norm(drive.positions[-1] - end) < 0.25
        assert drive.goal == tuple(end)
