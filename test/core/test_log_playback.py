"""A simulated robot's log played out as the driver's robot-log mode publishes it: in stamp
order, one block after another, the static transforms once, each drive counted once the robot
waited at its goal; and drive_routes going on from where the robot stands, on a given truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lirl_ros.core.robotlog.playback import LogPlayback
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes
from lirl_ros.core.worlds.mapgen import generate_map


@pytest.fixture(scope="module")
def world():
    return generate_map(16, 16, seed=1, kind="terrain", resolution=0.25)


def test_routes_go_on_from_a_start_on_a_given_truth(world):
    rng = np.random.default_rng(0)
    first = drive_routes(world, 1.0, 3, rng)
    more = drive_routes(world, 1.0, 2, rng, start=int(first[-1][-1]))
    assert more[0][0] == first[-1][-1] and more[1][0] == more[0][-1]
    stripped = generate_map(16, 16, seed=1, kind="terrain", resolution=0.25)
    object.__setattr__(stripped, "true_reward", None)  # a world rebuilt from messages
    with pytest.raises(ValueError, match="no hidden reward"):
        drive_routes(stripped, 1.0, 1, rng)
    again = drive_routes(stripped, 1.0, 2, np.random.default_rng(5), reward=world.true_reward)
    assert [r.tolist() for r in again] == [
        r.tolist() for r in drive_routes(world, 1.0, 2, np.random.default_rng(5))]
    with pytest.raises(ValueError, match="not a free cell"):
        drive_routes(world, 1.0, 1, rng, start=int(np.flatnonzero(world.blocked)[0]))


def test_playback_hands_out_two_blocks_in_stamp_order_and_counts_each_drive(world):
    rng = np.random.default_rng(2)
    logger = RobotLogger(speed=2.0, wait=1.0, odom_rate=50.0, tf_rate=25.0, amcl_rate=5.0,
                         start=0.0, prefix="r/")
    routes = drive_routes(world, 1.0, 3, rng)
    first = logger.log(world, routes, rng)
    playback = LogPlayback()
    playback.extend(first)
    later = RobotLogger(speed=2.0, wait=1.0, odom_rate=50.0, tf_rate=25.0, amcl_rate=5.0,
                        start=playback.end + 0.02, prefix="r/")
    second = later.log(world, drive_routes(world, 1.0, 2, rng, start=int(routes[-1][-1])), rng)
    playback.extend(second)
    assert playback.drives_left == 5
    stamps, drives, kinds = [], [], {}
    t = playback.next_stamp
    while math.isfinite(playback.next_stamp):
        due = playback.due(t)
        for kind in ("static", "transforms", "odometry", "localiser", "goals"):
            items = getattr(due, kind)
            kinds[kind] = kinds.get(kind, 0) + len(items)
            assert all(item.stamp <= t for item in items)
            stamps += [item.stamp for item in items]
        assert len(due.routes) == len(due.goals)
        drives.append(due.drives)
        t += 0.1
    assert kinds["static"] == 1  # latched: one copy however many blocks
    assert kinds["odometry"] == len(first.odometry) + len(second.odometry)
    assert kinds["goals"] == 5 and sum(drives) == 5 and playback.drives_left == 0
    assert playback.due(math.inf).drives == 0
    # a drive ends when the next one sets off (its goal), the last with the log's last pose
    fresh = LogPlayback()
    fresh.extend(first)
    next_goal = first.goals[1].stamp
    assert fresh.due(next_goal - 1e-6).drives == 0 and fresh.due(next_goal).drives == 1
    assert fresh.due(first.odometry[-1].stamp - 1e-6).drives == 1
    assert fresh.due(first.odometry[-1].stamp).drives == 1 and fresh.drives_left == 0
