"""A simulated robot's log played out in stamp order, as a live robot publishes it.

The driver's robot-log mode (nodes/driver.py) appends the log of each block of drives
(core.robotlog.simulate) and asks, at every tick, what came due by the log time that the clock
maps to: the transforms, odometry, localiser poses and goals up to then, in stamp order, and
how many drives ended (a drive ends when the robot sets off for the next goal, or with the last
pose of the log: after its wait at the goal). No ROS here; the node maps stamps onto its clock.
"""

from __future__ import annotations

import heapq
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lirl_ros.core.robotlog.simulate import LoggedPose, LoggedTransform, RobotLog

__all__ = ["Due", "LogPlayback"]


@dataclass
class Due:
    """What came due by one log time, each list in stamp order."""

    static: list[LoggedTransform] = field(default_factory=list)
    transforms: list[LoggedTransform] = field(default_factory=list)
    odometry: list[LoggedPose] = field(default_factory=list)
    localiser: list[LoggedPose] = field(default_factory=list)
    goals: list[LoggedPose] = field(default_factory=list)
    routes: list[np.ndarray] = field(default_factory=list)  # the cells each goal's drive plans
    drives: int = 0  # drives that ended


class LogPlayback:
    """Logs appended one after another, handed out by log time."""

    def __init__(self) -> None:
        self._events: list[tuple[float, int, int, str, object]] = []  # a heap
        self._ends: deque[float] = deque()  # when each queued drive ends, in order
        self._routes: deque[np.ndarray] = deque()  # each queued goal's route, in order
        self._static_sent = False
        self._order = 0  # ties keep the order they were added in
        self.end = -math.inf  # the last stamp queued

    @property
    def next_stamp(self) -> float:
        """The earliest stamp not handed out yet (inf when nothing waits)."""
        return self._events[0][0] if self._events else math.inf

    @property
    def drives_left(self) -> int:
        """Drives queued that have not ended yet."""
        return len(self._ends)

    def extend(self, log: RobotLog) -> None:
        """Queue a log (stamps after what is queued); its static transforms only the first time:
        they are latched, one copy is the robot's."""
        kinds: list[tuple[str, list]] = [
            ("transforms", [t for t in log.transforms if not t.static]),
            ("odometry", log.odometry), ("localiser", log.localiser), ("goals", log.goals)]
        if not self._static_sent:
            kinds.insert(0, ("static", [t for t in log.transforms if t.static]))
            self._static_sent = True
        for rank, (kind, items) in enumerate(kinds):
            for item in items:
                heapq.heappush(self._events, (item.stamp, rank, self._order, kind, item))
                self._order += 1
                self.end = max(self.end, item.stamp)
        starts = [goal.stamp for goal in log.goals[1:]]
        last = log.odometry[-1].stamp if log.odometry else self.end
        self._ends.extend([*starts, last][:len(log.goals)])
        self._routes.extend(log.routes[:len(log.goals)])

    def due(self, until: float) -> Due:
        """Everything stamped at or before `until`, and the drives that ended by then."""
        out = Due()
        while self._events and self._events[0][0] <= until:
            _, _, _, kind, item = heapq.heappop(self._events)
            getattr(out, kind).append(item)
            if kind == "goals":
                out.routes.append(self._routes.popleft())
        while self._ends and self._ends[0] <= until:
            self._ends.popleft()
            out.drives += 1
        return out
