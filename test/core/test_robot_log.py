"""A simulated robot's log, read back as a learner reads it: odometry through TF, or the
localiser's poses, cut into drives that retrace the routes the robot planned."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lirl_ros.core.io.poses import ReceivedPose
from lirl_ros.core.robotlog.drives import DriveCutter, DriveRules
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes
from lirl_ros.core.robotlog.stream import PoseStream
from lirl_ros.core.robotlog.transforms import Transform, TransformBuffer
from lirl_ros.core.worlds.mapworld import positions_to_cells
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, zoned_map


@pytest.fixture(scope="module")
def world():
    return zoned_map(60, 40, seed=3, resolution=0.05)


def planar(x: float, y: float, yaw: float) -> Transform:
    return Transform(np.array([x, y, 0.0]), np.array([0.0, 0.0, math.sin(yaw / 2),
                                                      math.cos(yaw / 2)]))


def read_back(log, cell: float, use_odometry: bool) -> list:
    """Feed the log in stamp order, as a bag replays it; the drives it gives."""
    buffer = TransformBuffer()
    stream = PoseStream("map", buffer, DriveCutter(DriveRules(), cell))
    poses = log.odometry if use_odometry else log.localiser
    events = [(t.stamp, 0, t) for t in log.transforms]
    events += [(p.stamp, 1, p) for p in poses] + [(g.stamp, 2, g) for g in log.goals]
    drives = []
    for _, kind, item in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            buffer.add(item.parent, item.child, item.stamp, planar(item.x, item.y, item.yaw),
                       static=item.static)
            drives += stream.release()
            continue
        pose = ReceivedPose(item.stamp, item.frame_id, np.array([item.x, item.y, 0.0]),
                            planar(0, 0, item.yaw).rotation, math.sqrt(item.variance))
        drives += stream.pose(pose) if kind == 1 else stream.goal(pose)
    return drives + stream.finish()


@pytest.mark.parametrize("use_odometry", [True, False], ids=["odometry+tf", "localiser"])
def test_drives_retrace_the_planned_routes(world, use_odometry):
    rng = np.random.default_rng(0)
    routes = drive_routes(world, 1.0, 6, rng)
    log = RobotLogger().log(world, routes, rng)
    drives = read_back(log, world.geometry.resolution * 5, use_odometry)
    assert len(drives) == len(routes)
    assert [d.end_reason for d in drives] == ["stop"] * len(routes)  # each waits at its goal
    for drive, route in zip(drives, routes):
        centres = world.geometry.cell_centres(route)
        # every pose lies on the route: within half a diagonal step of a cell centre (plus the
        # localiser's noise, or odometry's drift between two map -> odom samples)
        gap = np.min(np.linalg.norm(drive.positions[:, None] - centres[None], axis=2), axis=1)
        assert gap.max() < (0.04 if use_odometry else 0.15)
        assert math.dist(drive.positions[-1], centres[-1]) < 0.25
        assert drive.goal == pytest.approx(tuple(centres[-1]))
        if use_odometry:  # (the localiser's 3 cm noise moves poses into 5 cm neighbours)
            cells = positions_to_cells(world.geometry, drive.positions)
            assert np.isin(cells, route).mean() > 0.9  # diagonals graze a corner's neighbours


def test_a_good_robot_keeps_out_of_the_keepout_zones_and_a_bad_one_does_not(world):
    rng = np.random.default_rng(1)
    keepout = world.layers[KEEPOUT_LAYER] > 0
    good = np.concatenate(drive_routes(world, 1.0, 20, rng))
    bad = np.concatenate(drive_routes(world, -1.0, 20, rng))
    assert keepout[good].mean() < 0.02 < 0.2 < keepout[bad].mean()
