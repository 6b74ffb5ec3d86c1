"""A small transform buffer: poses in any frame reach the map's frame through /tf and /tf_static.

The rules are tf2's (BufferCore), so a log that tf2 accepts is read the same way here: frame
names lose a leading slash and are otherwise used as they are (a robot's namespace prefix, such
as ``robot1/odom``, names a frame of its own); each child frame has one parent at a time; a
dynamic transform is interpolated between the two samples around the asked time (translation
linearly, rotation by slerp) and never extrapolated; a static transform holds at every time;
samples older than the cache time behind an edge's newest are dropped; a quaternion whose squared
norm is off 1 by more than tf2's tolerance, or any NaN, is refused. Unlike tf2, an edge that
would close a loop is refused when it arrives (tf2 finds it at lookup), so a lookup never walks
a cycle. No rclpy: the learner node and offline replay share this one buffer.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CACHE_SECONDS",
    "QUATERNION_TOLERANCE",
    "Transform",
    "TransformBuffer",
    "TransformUnavailable",
    "frame_name",
]

#: How long dynamic samples are kept behind an edge's newest one (tf2's default cache time).
CACHE_SECONDS = 10.0
#: A quaternion is refused when its squared norm is off 1 by more than this (tf2's tolerance).
QUATERNION_TOLERANCE = 1e-2
#: At most this many frames, and samples per edge, so a flood of transforms stays bounded.
MAX_FRAMES = 1_000
MAX_SAMPLES_PER_EDGE = 100_000
#: Longest chain a lookup follows (frames between a frame and its root).
MAX_DEPTH = 1_000


class TransformUnavailable(LookupError):
    """No transform for a lookup; ``pending`` when it may still come (asked past the newest
    sample of a chain that exists), so a caller holds the pose instead of dropping it."""

    def __init__(self, reason: str, *, pending: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.pending = pending


def frame_name(name: str) -> str:
    """A frame id as tf2 keys it: without its leading slash(es)."""
    return str(name).lstrip("/")


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions given as (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v rotated by the unit quaternion q (x, y, z, w)."""
    u, w = q[:3], q[3]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _slerp(a: np.ndarray, b: np.ndarray, fraction: float) -> np.ndarray:
    """Spherical interpolation between unit quaternions, along the shorter arc."""
    dot = float(np.dot(a, b))
    if dot < 0.0:
        b, dot = -b, -dot
    if dot > 0.9995:  # nearly equal: the linear blend is exact to rounding
        out = a + fraction * (b - a)
        return out / np.linalg.norm(out)
    angle = math.acos(min(dot, 1.0))
    sin = math.sin(angle)
    return (math.sin((1.0 - fraction) * angle) * a + math.sin(fraction * angle) * b) / sin


@dataclass(frozen=True)
class Transform:
    """A rigid transform: p_parent = rotation * p_child + translation (a tf2 parent <- child)."""

    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    @staticmethod
    def checked(translation: Sequence[float], rotation: Sequence[float]) -> Transform:
        """A Transform from message values; ValueError for NaN or infinite values or a
        quaternion off unit norm by more than tf2 allows (otherwise it is normalised)."""
        t = np.asarray(translation, dtype=float).reshape(3)
        q = np.asarray(rotation, dtype=float).reshape(4)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise ValueError("transform has a NaN or infinite value")
        norm2 = float(q @ q)
        if abs(norm2 - 1.0) > QUATERNION_TOLERANCE:
            raise ValueError(f"quaternion is not normalised (squared norm {norm2:.6g})")
        return Transform(t, q / math.sqrt(norm2))

    def __mul__(self, other: Transform) -> Transform:
        """self * other: first other, then self (a -> b composed with b -> c gives a -> c)."""
        return Transform(self.translation + _rotate(self.rotation, other.translation),
                         _quaternion_product(self.rotation, other.rotation))

    def inverse(self) -> Transform:
        conjugate = self.rotation * np.array([-1.0, -1.0, -1.0, 1.0])
        return Transform(-_rotate(conjugate, self.translation), conjugate)

    def apply(self, point: Sequence[float]) -> np.ndarray:
        """A point of the child frame in the parent frame."""
        return self.translation + _rotate(self.rotation, np.asarray(point, dtype=float))

    @property
    def yaw(self) -> float:
        """The heading about z (radians), as a planar robot reads its rotation."""
        x, y, z, w = self.rotation
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    def interpolate(self, other: Transform, fraction: float) -> Transform:
        return Transform(self.translation + fraction * (other.translation - self.translation),
                         _slerp(self.rotation, other.rotation, fraction))


@dataclass
class _Edge:
    """One child's link to its parent: a static transform, or time-stamped samples."""

    parent: str
    static: Transform | None = None
    stamps: list[float] = field(default_factory=list)
    samples: list[Transform] = field(default_factory=list)

    def at(self, stamp: float | None, child: str) -> Transform:
        if self.static is not None:
            return self.static
        if stamp is None:
            return self.samples[-1]
        first, last = self.stamps[0], self.stamps[-1]
        if stamp > last:
            raise TransformUnavailable(
                f"{self.parent} -> {child}: asked at {stamp:.3f}, newest is {last:.3f}",
                pending=True)
        if stamp < first:
            raise TransformUnavailable(
                f"{self.parent} -> {child}: asked at {stamp:.3f}, oldest kept is {first:.3f}")
        i = bisect.bisect_left(self.stamps, stamp)
        if self.stamps[i] == stamp:
            return self.samples[i]
        t0, t1 = self.stamps[i - 1], self.stamps[i]
        return self.samples[i - 1].interpolate(self.samples[i], (stamp - t0) / (t1 - t0))


class TransformBuffer:
    """The transforms of a log or a live /tf, /tf_static pair; looked up as tf2 does."""

    def __init__(self, cache_seconds: float = CACHE_SECONDS, max_frames: int = MAX_FRAMES) -> None:
        if not cache_seconds > 0.0:
            raise ValueError(f"cache_seconds must be > 0, got {cache_seconds}")
        self.cache_seconds = float(cache_seconds)
        self.max_frames = int(max_frames)
        self._edges: dict[str, _Edge] = {}

    @property
    def frames(self) -> set[str]:
        return set(self._edges) | {edge.parent for edge in self._edges.values()}

    def add(self, parent: str, child: str, stamp: float, transform: Transform,
            static: bool = False) -> str | None:
        """Store parent <- child at `stamp`; returns why it was refused, or None."""
        parent, child = frame_name(parent), frame_name(child)
        if not parent or not child:
            return "transform with an empty frame id"
        if parent == child:
            return f"transform from {child!r} to itself"
        if not math.isfinite(stamp):
            return "transform with a non-finite stamp"
        if self._ancestor(parent, child):
            return f"transform {parent} -> {child} would close a loop"
        edge = self._edges.get(child)
        if edge is None:
            if len(self.frames | {parent, child}) > self.max_frames:
                return f"more than {self.max_frames} frames"
            edge = self._edges[child] = _Edge(parent)
        elif edge.parent != parent:  # re-parented (tf2 allows it): the old chain's samples go
            edge = self._edges[child] = _Edge(parent)
        if static:
            edge.static, edge.stamps, edge.samples = transform, [], []
            return None
        edge.static = None
        return self._insert(edge, child, float(stamp), transform)

    def _insert(self, edge: _Edge, child: str, stamp: float, transform: Transform) -> str | None:
        if edge.stamps and stamp < edge.stamps[-1] - self.cache_seconds:
            return (f"transform {edge.parent} -> {child} at {stamp:.3f} is older than the "
                    f"cache ({self.cache_seconds:g} s behind {edge.stamps[-1]:.3f})")
        i = bisect.bisect_left(edge.stamps, stamp)
        if i < len(edge.stamps) and edge.stamps[i] == stamp:
            edge.samples[i] = transform
            return None
        edge.stamps.insert(i, stamp)
        edge.samples.insert(i, transform)
        horizon = edge.stamps[-1] - self.cache_seconds
        drop = bisect.bisect_left(edge.stamps, horizon)
        drop = max(drop, len(edge.stamps) - MAX_SAMPLES_PER_EDGE)
        if drop > 0:
            del edge.stamps[:drop], edge.samples[:drop]
        return None

    def _ancestor(self, frame: str, candidate: str) -> bool:
        """Whether `candidate` is `frame` or one of its ancestors."""
        for _ in range(MAX_DEPTH + 1):
            if frame == candidate:
                return True
            edge = self._edges.get(frame)
            if edge is None:
                return False
            frame = edge.parent
        return True  # deeper than any lookup follows: treat as a loop

    def _chain(self, frame: str) -> list[str]:
        """frame, its parent, ... up to its root."""
        chain = [frame]
        while frame in self._edges:
            frame = self._edges[frame].parent
            chain.append(frame)
            if len(chain) > MAX_DEPTH:
                raise TransformUnavailable(f"frame {chain[0]!r} is more than {MAX_DEPTH} deep")
        return chain

    def lookup(self, target: str, source: str, stamp: float | None = None) -> Transform:
        """The transform taking points of `source` into `target` at `stamp` (None = the
        newest each edge has); TransformUnavailable says why there is none."""
        target, source = frame_name(target), frame_name(source)
        known = self.frames
        for frame in (target, source):
            if frame not in known:
                raise TransformUnavailable(f"frame {frame!r} is unknown", pending=True)
        up_source, up_target = self._chain(source), self._chain(target)
        common = next((frame for frame in up_source if frame in set(up_target)), None)
        if common is None:
            raise TransformUnavailable(f"{source!r} and {target!r} are not connected",
                                       pending=True)
        to_common = self._up(up_source, common, stamp)
        from_target = self._up(up_target, common, stamp)
        return from_target.inverse() * to_common

    def _up(self, chain: list[str], common: str, stamp: float | None) -> Transform:
        """common <- chain[0], composed edge by edge."""
        result = Transform()
        for child in chain[: chain.index(common)]:
            result = self._edges[child].at(stamp, child) * result
        return result
