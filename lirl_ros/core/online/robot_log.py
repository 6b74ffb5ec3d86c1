"""A robot's own log into the learner: /tf and /tf_static, pose streams and goals become drives.

Each pose topic is one demonstrator (its topic is the demonstrator id) with the proficiency its
topic was given, and its message type is the topic's (nav_msgs/Odometry,
geometry_msgs/PoseWithCovarianceStamped or geometry_msgs/PoseStamped; a topic seen with two
types is refused). Poses reach the map's frame through one TransformBuffer and are cut into
drives by the DriveRules on the world's learning cells (core.robotlog); a finished drive goes to
the learner as a path in the map's frame. Goals (a PoseStamped topic) end the drive under way
of every stream. Poses and goals before any world are held (a bounded number) until one comes.
The live node and offline replay feed the same intake, so they cut the same drives.
"""

from __future__ import annotations

from collections import Counter, deque
from typing import Any

import numpy as np

from lirl_ros.core.io.messages import ReceivedPath
from lirl_ros.core.io.poses import POSE, POSE_TYPES, pose_from_msg, transforms_from_msg
from lirl_ros.core.robotlog.drives import Drive, DriveCutter, DriveRules
from lirl_ros.core.robotlog.stream import PoseStream
from lirl_ros.core.robotlog.transforms import TransformBuffer
from lirl_ros.core.worlds.world import GridGeometry

__all__ = ["MAX_EARLY", "ROBOT_LOG_KINDS", "RobotLogIntake"]

#: What the intake takes: transforms (/tf), static transforms (/tf_static), a pose of a pose
#: topic, a goal.
ROBOT_LOG_KINDS = ("transforms", "static_transforms", "pose", "goal")
#: Poses and goals held before any world (then refused, counted "no world").
MAX_EARLY = 100_000
#: Most pose topics one learner follows.
MAX_STREAMS = 64

#: A finished drive as the learner takes a path: (path in the map frame, proficiency, topic).
DrivePath = tuple[ReceivedPath, float, str]


class RobotLogIntake:
    """Transforms, poses and goals in; finished drives out, as paths in the map's frame."""

    def __init__(self, rules: DriveRules, max_steps: int) -> None:
        self.rules = rules
        self.max_steps = int(max_steps)
        self.transforms = TransformBuffer()
        self.counts: Counter[str] = Counter()  # refused inputs and drive cuts, by reason
        self._types: dict[str, str] = {}  # pose topic -> its message type
        self._streams: dict[str, tuple[PoseStream, float]] = {}
        self._frame = ""
        self._geometry: GridGeometry | None = None
        self._early: deque[tuple[str, str, Any, float]] = deque()

    def receive(self, kind: str, msg: Any, source: str, proficiency: float,
                msgtype: str) -> list[DrivePath]:
        """One message of a kind in ROBOT_LOG_KINDS; the drives it finished."""
        if kind in ("transforms", "static_transforms"):
            return self._transforms(msg, static=kind == "static_transforms")
        if kind == "pose" and self._types.setdefault(source, msgtype) != msgtype:
            self.counts[f"type conflict: {source[:64]} is {self._types[source]}"] += 1
            return []
        if kind == "pose" and msgtype not in POSE_TYPES:
            self.counts[f"not a pose type: {msgtype[:64]}"] += 1
            return []
        if self._geometry is None:
            if len(self._early) >= MAX_EARLY:
                self.counts["no world: too many poses before any map"] += 1
            else:
                self._early.append((kind, source, msg, proficiency))
            return []
        return self._pose_or_goal(kind, source, msg, proficiency)

    def topic_types(self, source: str, types: tuple[str, ...]) -> str | None:
        """What a live graph says a pose topic carries: None when it is exactly one pose type
        (taken as the topic's), else why not, counted as a message of it would be."""
        if len(types) == 1 and types[0] in POSE_TYPES and self._types.setdefault(
                source, types[0]) == types[0]:
            return None
        if len(types) == 1 and types[0] in POSE_TYPES:
            reason = f"type conflict: {source[:64]} is {self._types[source]}"
        elif len(types) == 1:
            reason = f"not a pose type: {types[0][:64]}"
        else:
            reason = f"type conflict: {source[:64]} has {', '.join(t[:64] for t in types[:4])}"
        self.counts[reason] += 1
        return reason

    def _pose_or_goal(self, kind: str, source: str, msg: Any, proficiency: float
                      ) -> list[DrivePath]:
        try:
            pose = pose_from_msg(msg, self._types[source] if kind == "pose" else POSE)
        except Exception as error:  # noqa: BLE001 - input never takes the learner down
            self.counts[f"unusable {kind} ({type(error).__name__})"] += 1
            return []
        if kind == "goal":
            return [drive for topic, (stream, p) in self._streams.items()
                    for drive in self._paths(topic, p, stream.goal(pose))]
        if source not in self._streams and len(self._streams) >= MAX_STREAMS:
            self.counts[f"more than {MAX_STREAMS} pose topics"] += 1
            return []
        stream, p = self._streams.setdefault(source, (self._new_stream(), proficiency))
        self.counts["poses read"] += 1  # decoded and handed to its stream
        return self._paths(source, p, stream.pose(pose))

    def _transforms(self, msg: Any, static: bool) -> list[DrivePath]:
        try:
            received, refused = transforms_from_msg(msg)
        except Exception as error:  # noqa: BLE001
            received, refused = [], [f"unusable transforms ({type(error).__name__})"]
        for item in received:
            reason = self.transforms.add(item.parent, item.child, item.stamp, item.transform,
                                         static=static)
            if reason is not None:
                refused.append(f"transform refused: {reason.split(' at ')[0][:96]}")
        self.counts.update(reason.split(":")[0] for reason in refused)
        return [drive for topic, (stream, p) in self._streams.items()
                for drive in self._paths(topic, p, stream.release())]

    def _new_stream(self) -> PoseStream:
        geometry = self._geometry
        cutter = DriveCutter(self.rules, geometry.resolution, geometry.origin[:2],
                             self.max_steps)
        return PoseStream(self._frame, self.transforms, cutter)

    def _paths(self, topic: str, proficiency: float, drives: list[Drive]) -> list[DrivePath]:
        stamps = [np.round(d.stamps * 1e9).astype(np.int64) for d in drives]
        return [(ReceivedPath(self._frame, d.positions, s), proficiency, topic)
                for d, s in zip(drives, stamps)]

    def enter(self, frame_id: str, geometry: GridGeometry) -> list[DrivePath]:
        """A new world: drives under way end with the old one (dropped, counted), the cutters
        follow the new learning cells, and what was held before any world is fed in."""
        for stream, _ in self._streams.values():
            self.counts["drive under way when the world changed"] += bool(stream.finish())
        self._streams = {}
        self._frame, self._geometry = frame_id or "map", geometry
        held, self._early = self._early, deque()
        return [drive for kind, source, msg, p in held
                for drive in self._pose_or_goal(kind, source, msg, p)]

    def finish(self) -> list[DrivePath]:
        """The end of a log or shutdown: every drive under way is handed over."""
        return [drive for topic, (stream, p) in self._streams.items()
                for drive in self._paths(topic, p, stream.finish())]

    def records(self) -> dict[str, int]:
        """Refusals, held and dropped poses, and drive cuts by reason (for the status)."""
        out = Counter(self.counts)
        for stream, _ in self._streams.values():
            out.update({f"cut: {reason}": n for reason, n in stream.cutter.cuts.items()})
            out.update({f"pose refused: {r}": n for r, n in stream.cutter.refused.items()})
            out.update(stream.dropped)
        if self._early:
            out["held before any world"] = len(self._early)
        return dict(out)
