"""One demonstrator's pose stream, taken into the map's frame and cut into drives.

A pose is looked up in the shared TransformBuffer at its own stamp. One whose transform has not
arrived yet (asked past the newest sample of a chain that may still grow) is held, in order,
so that the poses behind it wait too; held poses are let go as transforms arrive, and dropped
(counted "no transform") when more than ``max_held`` wait or when the stream's newest stamp is
``max_hold_seconds`` past them. Ages are measured in the log's own time, so offline replay is
deterministic. A pose the buffer can never transform (an unknown past, no chain) is dropped at
once under the same count. A goal joins the held poses at its stamp, so that it cuts the drive
where it was given, behind the poses before it, however late their transforms come; a goal
stamped off the held poses' span by more than gap_seconds (unset, another clock) joins behind
them all, and goals count toward ``max_held`` as poses do.
"""

from __future__ import annotations

import math
from collections import Counter, deque

from lirl_ros.core.io.poses import ReceivedPose
from lirl_ros.core.robotlog.drives import Drive, DriveCutter
from lirl_ros.core.robotlog.transforms import TransformBuffer, TransformUnavailable, frame_name

__all__ = ["MAX_HELD", "MAX_HOLD_SECONDS", "PoseStream"]

#: Poses one stream holds while their transforms are missing.
MAX_HELD = 1_000
#: How far (s, log time) the stream's newest pose may run ahead of a held one.
MAX_HOLD_SECONDS = 5.0


class PoseStream:
    """Poses of one topic -> drives in the map frame (`target_frame`)."""

    def __init__(self, target_frame: str, transforms: TransformBuffer, cutter: DriveCutter,
                 max_held: int = MAX_HELD, max_hold_seconds: float = MAX_HOLD_SECONDS) -> None:
        self.target_frame = frame_name(target_frame)
        self.transforms = transforms
        self.cutter = cutter
        self.max_held = int(max_held)
        self.max_hold_seconds = float(max_hold_seconds)
        self.dropped: Counter[str] = Counter()
        self._held: deque[tuple[ReceivedPose, bool]] = deque()  # (pose, is it a goal)
        self._newest = -math.inf

    @property
    def held(self) -> int:
        return len(self._held)

    def pose(self, pose: ReceivedPose) -> list[Drive]:
        """One received pose; the drives it (or the poses it let go) finished."""
        self._newest = max(self._newest, pose.stamp)
        self._hold(len(self._held), pose, False)
        return self.release()

    def _hold(self, at: int, pose: ReceivedPose, is_goal: bool) -> None:
        """Hold a pose or goal at place `at`; past max_held the oldest go, counted."""
        self._held.insert(at, (pose, is_goal))
        while len(self._held) > self.max_held:
            _, dropped_goal = self._held.popleft()
            self.dropped["goal without a transform" if dropped_goal else "no transform"] += 1

    def release(self) -> list[Drive]:
        """Let held poses go whose transforms are there now (call after new transforms)."""
        done: list[Drive] = []
        while self._held:
            pose, is_goal = self._held[0]
            try:
                x, y = self._in_target(pose)
            except TransformUnavailable as missing:
                if missing.pending and self._newest - pose.stamp <= self.max_hold_seconds:
                    break  # may still come: it and everything behind it wait
                self._held.popleft()
                self.dropped["goal without a transform" if is_goal else "no transform"] += 1
                continue
            self._held.popleft()
            if is_goal:
                done += self.cutter.goal(x, y, pose.stamp)
            else:
                done += self.cutter.push(pose.stamp, x, y, pose.position_std)
        return done

    def _in_target(self, pose: ReceivedPose) -> tuple[float, float]:
        frame = frame_name(pose.frame_id) or self.target_frame
        if frame == self.target_frame:
            return float(pose.position[0]), float(pose.position[1])
        point = self.transforms.lookup(self.target_frame, frame, pose.stamp).apply(pose.position)
        return float(point[0]), float(point[1])

    def goal(self, pose: ReceivedPose) -> list[Drive]:
        """A goal (geometry_msgs/PoseStamped) for this stream's robot: the drive under way
        ends at the goal's stamp; a goal that cannot be taken into the map frame is dropped
        and counted."""
        at = len(self._held)
        gap = self.cutter.rules.gap_seconds
        # a stamp off the held poses' span (unset, or another clock's) was given when heard
        if self._held and self._held[0][0].stamp - gap <= pose.stamp <= self._newest + gap:
            while at > 0 and self._held[at - 1][0].stamp > pose.stamp:
                at -= 1  # behind the held poses before it, ahead of those after it
        self._hold(at, pose, True)
        return self.release()

    def finish(self) -> list[Drive]:
        """End of the log or shutdown: held poses that can go do; the drive under way ends."""
        self._newest = math.inf  # nothing more will come: what still waits is dropped
        done = self.release()
        return done + self.cutter.finish()
