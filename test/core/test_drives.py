"""Pose streams cut into drives: where they stop, pause, jump, lose localisation or change goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lirl_ros.core.robotlog.drives import DriveCutter, DriveRules

RATE = 20.0  # poses a second, as odometry publishes
CELL = 0.25


def drive(cutter: DriveCutter, start: float, a: tuple[float, float], b: tuple[float, float],
          speed: float = 0.5, **std) -> tuple[list, float]:
    """Poses from a to b at `speed`, from time `start`; (finished drives, the end time)."""
    length = math.dist(a, b)
    n = max(2, int(length / speed * RATE))
    done = []
    for i in range(n + 1):
        f = i / n
        done += cutter.push(start + i / RATE, a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]),
                            **std)
    return done, start + n / RATE


def stand(cutter: DriveCutter, start: float, at: tuple[float, float], seconds: float) -> tuple[list, float]:
    done, n = [], int(seconds * RATE)
    for i in range(1, n + 1):
        done += cutter.push(start + i / RATE, at[0] + 0.01 * math.sin(i), at[1])  # jitter
    return done, start + n / RATE


def test_stops_end_drives_where_the_robot_arrived():
    cutter = DriveCutter(DriveRules(), CELL)
    done, t = drive(cutter, 0.0, (0.0, 0.0), (3.0, 0.0))
    more, t = stand(cutter, t, (3.0, 0.0), 5.0)
    done += more
    more, t = drive(cutter, t, (3.0, 0.0), (3.0, 2.0))
    done += more
    more, t = stand(cutter, t, (3.0, 2.0), 5.0)
    done += more + cutter.finish()
    assert [d.end_reason for d in done] == ["stop", "stop"]
    np.testing.assert_allclose(done[0].positions[0], [0.0, 0.0])
    assert math.dist(done[0].positions[-1], (3.0, 0.0)) < CELL
    assert math.dist(done[1].positions[0], (3.0, 0.0)) < CELL
    assert math.dist(done[1].positions[-1], (3.0, 2.0)) < CELL
    assert done[0].end < done[1].start and done[1].end < t
    assert cutter.cuts == {"stop": 2}


def test_gaps_jumps_and_a_lost_localiser_cut_and_are_counted():
    cutter = DriveCutter(DriveRules(gap_seconds=2.0, max_jump=1.0, max_pose_std=0.5), CELL)
    done, t = drive(cutter, 0.0, (0.0, 0.0), (2.0, 0.0))
    more, t = drive(cutter, t + 5.0, (2.0, 0.0), (4.0, 0.0))  # 5 s of silence
    done += more
    more, t = drive(cutter, t + 0.05, (7.0, 0.0), (9.0, 0.0))  # relocalised 3 m ahead
    done += more
    more, t = drive(cutter, t + 0.05, (9.0, 0.0), (9.0, 1.0), std=0.8)  # the localiser is lost
    done += more
    more, t = drive(cutter, t + 0.05, (9.0, 1.0), (9.0, 3.0))
    done += more + cutter.finish()
    assert [d.end_reason for d in done] == ["gap", "jump", "lost localisation", "end of log"]
    assert cutter.cuts["gap"] == 1 and cutter.cuts["jump"] == 1
    assert all(np.all(np.diff(d.stamps) > 0) for d in done)


def test_a_new_goal_ends_the_drive_and_the_next_one_carries_it():
    cutter = DriveCutter(DriveRules(), CELL)
    done, t = drive(cutter, 0.0, (0.0, 0.0), (2.0, 0.0))
    done += cutter.goal(5.0, 5.0)
    more, t = drive(cutter, t + 0.05, (2.0, 0.0), (2.0, 2.0))
    done += more
    more, t = stand(cutter, t, (2.0, 2.0), 3.0)
    done += more
    more, t = drive(cutter, t + 0.05, (2.0, 2.0), (0.0, 2.0))
    done += more + cutter.finish()
    assert [d.end_reason for d in done] == ["goal", "stop", "end of log"]
    assert [d.goal for d in done] == [None, (5.0, 5.0), None]  # a stop consumes the goal


def test_a_stamped_goal_cuts_where_it_was_given_not_where_its_message_came():
    late = DriveCutter(DriveRules(), CELL)
    done, t = drive(late, 0.0, (0.0, 0.0), (4.0, 0.0))  # 8 s at 0.5 m/s
    done += late.goal(5.0, 5.0, stamp=7.0)  # given at x = 3.5, heard at x = 4
    more, t = drive(late, t + 0.05, (4.0, 0.0), (4.0, 2.0))
    done += more + late.finish()
    assert [(d.end_reason, d.goal) for d in done] == [("goal", None),
                                                       ("end of log", (5.0, 5.0))]
    assert done[0].end == pytest.approx(7.0) and done[0].positions[-1][0] == pytest.approx(3.5)
    assert done[1].start == pytest.approx(7.0)  # the cut pose starts the next drive
    assert np.all(np.diff(np.concatenate([done[0].stamps, done[1].stamps[1:]])) > 0)
    # a drive that set off after the goal was given heads for it, uncut
    early = DriveCutter(DriveRules(), CELL)
    done, t = stand(early, 0.0, (0.0, 0.0), 2.0)
    more, t = drive(early, t + 0.05, (0.0, 0.0), (1.0, 0.0))
    done += more + early.goal(5.0, 5.0, stamp=1.5) + early.finish()
    assert [(d.end_reason, d.goal) for d in done] == [("end of log", (5.0, 5.0))]
    # a stamp from another clock (further off than gap_seconds) cuts where the goal came
    other = DriveCutter(DriveRules(), CELL)
    done, t = drive(other, 100.0, (0.0, 0.0), (2.0, 0.0))
    done += other.goal(5.0, 5.0, stamp=3.0)
    assert [d.end_reason for d in done] == ["goal"] and done[0].end == pytest.approx(t)


def test_a_stream_that_never_stops_is_cut_at_max_steps():
    cutter = DriveCutter(DriveRules(), CELL, max_steps=20)
    done, _ = drive(cutter, 0.0, (0.0, 0.0), (50.0, 0.0))
    done += cutter.finish()
    assert len(done) >= 9 and all(d.end_reason == "too long" for d in done[:-1])
    cells = [len({math.floor(x / CELL) for x in d.positions[:, 0]}) for d in done]
    assert max(cells) <= 21  # 20 entered, the first shared with the drive before


def test_hostile_poses_are_refused_and_counted():
    cutter = DriveCutter(DriveRules(), CELL)
    cutter.push(1.0, 0.0, 0.0)
    assert cutter.push(0.5, 1.0, 0.0) == [] and cutter.push(1.0, 1.0, 0.0) == []
    cutter.push(2.0, math.nan, 0.0)
    cutter.push(2.0, 0.0, 0.0, std=math.nan)
    cutter.goal(math.inf, 0.0)
    assert cutter.refused == {"stamp not after the previous pose": 2, "non-finite pose": 2,
                              "non-finite goal": 1}
    with pytest.raises(ValueError, match="cell_size"):
        DriveCutter(DriveRules(), 0.0)
    with pytest.raises(ValueError, match="stop_seconds"):
        DriveRules(stop_seconds=-1.0)


def test_standing_still_all_along_makes_no_drive():
    cutter = DriveCutter(DriveRules(), CELL)
    done, t = stand(cutter, 0.0, (1.0, 1.0), 10.0)
    assert done + cutter.finish() == [] and cutter.cuts["stop"] == 0


def test_a_relocalisation_while_standing_does_not_join_the_next_drive():
    cutter = DriveCutter(DriveRules(max_jump=1.0), CELL)
    done, t = drive(cutter, 0.0, (0.0, 0.0), (2.0, 0.0))
    more, t = stand(cutter, t, (2.0, 0.0), 3.0)
    done += more
    more, t = drive(cutter, t + 0.05, (6.0, 0.0), (8.0, 0.0))  # relocalised 4 m away, then on
    done += more + cutter.finish()
    assert [d.end_reason for d in done] == ["stop", "end of log"]
    assert done[1].positions[0][0] == pytest.approx(6.0)  # not from where it stood
    assert np.all(np.abs(np.diff(done[1].positions[:, 0])) < 1.0)
