"""A continuous pose stream cut into drives, each from where the robot set off to where it stopped.

A robot logs where it is, not what it demonstrated: odometry at 20-50 Hz, a localiser's pose at
1-5 Hz, with long stops between drives. A drive ends where a person would say it ended: at a
stop (the robot stayed within one learning cell for ``stop_seconds``), at a gap in the stamps
(``gap_seconds``: the log or the localiser went quiet), at a jump longer than ``max_jump``
between two poses (a relocalisation), where the localiser is lost (position standard deviation
above ``max_pose_std``), at a new goal (at its stamp), when it grows past ``max_steps`` learning
cells (the learner's max_demonstration_length), and at the end of the log. Every cut is counted
by its reason, every refused pose too. Poses here are already in the map frame
(core.robotlog.transforms takes them there); the same cutter serves the live learner and
offline replay.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass

import numpy as np

from lirl_ros.core.config import Settings, setting

__all__ = ["Drive", "DriveCutter", "DriveRules"]

#: Learning cells one drive may enter before it is cut, unless told otherwise.
MAX_STEPS = 10_000


@dataclass(frozen=True)
class DriveRules(Settings):
    """Where a pose stream is cut into drives."""

    stop_seconds: float = setting(
        1.0, "a drive ends when the robot stayed within one learning cell this long (s)",
        low=0.0, high=3600.0, open_low=True)
    gap_seconds: float = setting(
        2.0, "a drive ends at a gap between two poses' stamps longer than this (s)",
        low=0.0, high=3600.0, open_low=True)
    max_jump: float = setting(
        1.0, "a drive ends at a jump between two poses longer than this (m: a relocalisation)",
        low=0.0, high=1e6, open_low=True)
    max_pose_std: float = setting(
        0.5, "a pose whose position standard deviation is above this ends the drive (m: the "
        "localiser is lost)", low=0.0, high=1e6, open_low=True)


@dataclass(frozen=True)
class Drive:
    """One drive: its poses (map frame), when it started and ended, why it ended, its goal."""

    stamps: np.ndarray  # (N,) seconds
    positions: np.ndarray  # (N, 2) metres in the map frame
    end_reason: str
    goal: tuple[float, float] | None = None

    @property
    def start(self) -> float:
        return float(self.stamps[0])

    @property
    def end(self) -> float:
        return float(self.stamps[-1])


class DriveCutter:
    """Poses in, finished drives out; `cuts` and `refused` count what happened and why."""

    def __init__(self, rules: DriveRules, cell_size: float,
                 origin: tuple[float, float] = (0.0, 0.0), max_steps: int = MAX_STEPS) -> None:
        if not (math.isfinite(cell_size) and cell_size > 0.0):
            raise ValueError(f"cell_size must be a positive number of metres, got {cell_size}")
        self.rules = rules
        self.max_steps = int(max_steps)  # the learner's max_demonstration_length
        self.cell_size = float(cell_size)
        self.origin = (float(origin[0]), float(origin[1]))
        self.cuts: Counter[str] = Counter()
        self.refused: Counter[str] = Counter()
        self._stamps: list[float] = []
        self._points: list[tuple[float, float]] = []
        self._goal: tuple[float, float] | None = None
        self._anchor = 0  # index of the pose where the robot last entered a new cell
        self._cells = 0  # cells entered in this drive
        self._cell: tuple[int, int] | None = None
        self._last: tuple[float, float, float] | None = None  # stamp, x, y of the last pose
        self._stopped_at: tuple[float, float] | None = None  # where a stop holds the robot

    def _cell_of(self, x: float, y: float) -> tuple[int, int]:
        return (math.floor((x - self.origin[0]) / self.cell_size),
                math.floor((y - self.origin[1]) / self.cell_size))

    def push(self, stamp: float, x: float, y: float, std: float = 0.0) -> list[Drive]:
        """One pose; the drives it finished (usually none)."""
        if not all(math.isfinite(v) for v in (stamp, x, y)) or math.isnan(std):
            self.refused["non-finite pose"] += 1
            return []
        if self._last is not None and stamp <= self._last[0]:
            self.refused["stamp not after the previous pose"] += 1
            return []
        done: list[Drive] = []
        last, self._last = self._last, (stamp, x, y)
        if std > self.rules.max_pose_std:
            self._end("lost localisation", done)
            self._stopped_at = None
            return done
        if last is not None and self._points:
            if stamp - last[0] > self.rules.gap_seconds:
                self._end("gap", done)
            elif math.hypot(x - last[1], y - last[2]) > self.rules.max_jump:
                self._end("jump", done)
        self._take(stamp, x, y, last, done)
        return done

    def _take(self, stamp: float, x: float, y: float, last: tuple[float, float, float] | None,
              done: list[Drive]) -> None:
        """A pose that passed the checks (`last` the one before it) joins the drive."""
        if self._stopped_at is not None:
            if self._within_cell(x, y, self._stopped_at):
                return  # still standing where the last drive stopped
            self._stopped_at = None
            if (last is not None and not self._points
                    and stamp - last[0] <= self.rules.gap_seconds
                    and math.hypot(x - last[1], y - last[2]) <= self.rules.max_jump):
                self._append(*last, done)  # set off: the drive starts at the last pose standing
        self._append(stamp, x, y, done)

    def _within_cell(self, x: float, y: float, at: tuple[float, float]) -> bool:
        return math.hypot(x - at[0], y - at[1]) < self.cell_size

    def _append(self, stamp: float, x: float, y: float, done: list[Drive]) -> None:
        self._stamps.append(stamp)
        self._points.append((x, y))
        cell = self._cell_of(x, y)
        if cell != self._cell:
            self._cell = cell
            self._cells += 1
        anchor = self._points[self._anchor]
        if not self._within_cell(x, y, anchor):
            self._anchor = len(self._points) - 1
        elif stamp - self._stamps[self._anchor] >= self.rules.stop_seconds:
            self._stop(done)
            return
        if self._cells > self.max_steps:
            self._end("too long", done, keep_last=True)

    def _stop(self, done: list[Drive]) -> None:
        """The robot stood within one cell for stop_seconds: the drive ends where it arrived."""
        arrived = self._points[self._anchor]
        del self._stamps[self._anchor + 1:], self._points[self._anchor + 1:]
        self._end("stop", done)
        self._stopped_at = arrived
        self._goal = None  # the goal was reached (or given up): the next drive awaits its own

    def goal(self, x: float, y: float, stamp: float | None = None) -> list[Drive]:
        """A new goal: the drive under way ends; the next ones head for (x, y).

        With its `stamp` the cut falls where the goal was given, not where its message arrived:
        poses of the drive under way stamped after it start the next drive (a goal message late
        behind the poses), and a drive that only set off after it is the goal's own, uncut."""
        done: list[Drive] = []
        if not (math.isfinite(x) and math.isfinite(y)):
            self.refused["non-finite goal"] += 1
            return done
        after = len(self._stamps)
        if stamp is not None and self._last is not None:
            first = self._stamps[0] if self._stamps else self._last[0]
            # a stamp further than gap_seconds off the drive is another clock's: cut where it came
            if first - self.rules.gap_seconds <= stamp <= self._last[0] + self.rules.gap_seconds:
                while after > 0 and self._stamps[after - 1] > stamp:
                    after -= 1
        if after == 0 and self._stamps:
            self._goal = (float(x), float(y))  # the drive set off after the goal was given
            return done
        later = list(zip(self._stamps[after:], self._points[after:]))
        del self._stamps[after:], self._points[after:]
        self._end("goal", done, keep_last=True)
        self._goal = (float(x), float(y))
        previous = (self._stamps[-1], *self._points[-1]) if self._stamps else None
        for pose_stamp, (px, py) in later:
            self._take(pose_stamp, px, py, previous, done)
            previous = (pose_stamp, px, py)
        return done

    def finish(self) -> list[Drive]:
        """The end of the log (or shutdown): the drive under way is handed over."""
        done: list[Drive] = []
        self._end("end of log", done)
        return done

    def _end(self, reason: str, done: list[Drive], keep_last: bool = False) -> None:
        """Close the drive under way; with keep_last its last pose starts the next one."""
        if len(self._points) >= 2 and self._cells >= 2:
            done.append(Drive(np.asarray(self._stamps), np.asarray(self._points), reason,
                              self._goal))
            self.cuts[reason] += 1
        elif self._points:
            self.cuts["no motion"] += 1
        tail = (self._stamps[-1], self._points[-1]) if keep_last and self._points else None
        self._stamps, self._points = [], []
        self._anchor, self._cells, self._cell = 0, 0, None
        if tail is not None:
            self._stamps.append(tail[0])
            self._points.append(tail[1])
            self._cell = self._cell_of(*tail[1])
            self._cells = 1
