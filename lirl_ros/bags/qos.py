"""QoS profiles as stored in rosbag2 metadata, without rclpy.

rosbag2 keeps each topic's *offered* QoS (one profile per publisher seen) so that playback can
offer the same: a latched (TRANSIENT_LOCAL) map must replay latched or late subscribers never
see it. rosbags' Qos enum values equal rmw's (and so rclpy's), which lets a node convert with
plain ints: ``QoSProfile(**topic_qos.policy_values())``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Union

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import parse_qos

_ZERO = QosTime(0, 0)  # rmw "default" duration (deadline/lifespan/lease unset = infinite)

#: REP-2003 style latched profile: KeepLast(1), RELIABLE, TRANSIENT_LOCAL.
LATCHED = Qos(
    QosHistory.KEEP_LAST,
    1,
    QosReliability.RELIABLE,
    QosDurability.TRANSIENT_LOCAL,
    _ZERO,
    _ZERO,
    QosLiveliness.AUTOMATIC,
    _ZERO,
    False,
)
#: The rclpy default for streams: KeepLast(10), RELIABLE, VOLATILE.
RELIABLE = LATCHED._replace(depth=10, durability=QosDurability.VOLATILE)
#: Sensor-data style: KeepLast(5), BEST_EFFORT, VOLATILE.
BEST_EFFORT = RELIABLE._replace(depth=5, reliability=QosReliability.BEST_EFFORT)

PRESETS: dict[str, Qos] = {"latched": LATCHED, "reliable": RELIABLE, "best_effort": BEST_EFFORT}

QosName = Literal["latched", "reliable", "best_effort"]
#: What add_topic accepts: a preset name, a rosbags Qos, a TopicQos, a rosbag2 v9 metadata dict,
#: an rclpy-like profile object (history/depth/reliability/durability attributes), or a list of
#: those (one per publisher).
QosSpec = Union[QosName, Qos, "TopicQos", Mapping[str, object], object, Sequence[object]]


def _ns(t: QosTime) -> int:
    return t.sec * 1_000_000_000 + t.nsec


def _time(ns: int) -> QosTime:
    return QosTime(*divmod(int(ns), 1_000_000_000))


@dataclass(frozen=True)
class TopicQos:
    """One offered QoS profile in plain values (policy names lower-case as rosbag2 v9 writes)."""

    history: str = "keep_last"
    depth: int = 10
    reliability: str = "reliable"
    durability: str = "volatile"
    liveliness: str = "automatic"
    deadline_ns: int = 0
    lifespan_ns: int = 0
    liveliness_lease_duration_ns: int = 0
    avoid_ros_namespace_conventions: bool = False

    @property
    def latched(self) -> bool:
        """True when late subscribers get the last sample (TRANSIENT_LOCAL)."""
        return self.durability == "transient_local"

    @classmethod
    def from_rosbags(cls, qos: Qos) -> TopicQos:
        """Convert rosbags' Qos (as read from a bag)."""
        return cls(
            history=qos.history.name.lower(),
            depth=int(qos.depth),
            reliability=qos.reliability.name.lower(),
            durability=qos.durability.name.lower(),
            liveliness=qos.liveliness.name.lower(),
            deadline_ns=_ns(qos.deadline),
            lifespan_ns=_ns(qos.lifespan),
            liveliness_lease_duration_ns=_ns(qos.liveliness_lease_duration),
            avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions),
        )

    def to_rosbags(self) -> Qos:
        """Convert to rosbags' Qos (for the writer)."""
        return Qos(
            QosHistory[self.history.upper()],
            int(self.depth),
            QosReliability[self.reliability.upper()],
            QosDurability[self.durability.upper()],
            _time(self.deadline_ns),
            _time(self.lifespan_ns),
            QosLiveliness[self.liveliness.upper()],
            _time(self.liveliness_lease_duration_ns),
            bool(self.avoid_ros_namespace_conventions),
        )

    def policy_values(self) -> dict[str, int]:
        """rmw/rclpy enum values, e.g. ``rclpy.qos.QoSProfile(**q.policy_values())``."""
        return {
            "history": QosHistory[self.history.upper()].value,
            "depth": int(self.depth),
            "reliability": QosReliability[self.reliability.upper()].value,
            "durability": QosDurability[self.durability.upper()].value,
            "liveliness": QosLiveliness[self.liveliness.upper()].value,
        }


def _policy(enum: type, value: object) -> object:
    """Accept an enum member, its int value (rmw/rclpy) or its name in any case."""
    if isinstance(value, enum):
        return value
    if isinstance(value, str):
        return enum[value.upper()]
    return enum(int(value))  # rclpy policies are IntEnums with rmw's values


def _duration_ns(value: object) -> int:
    if value is None:
        return 0
    if isinstance(value, QosTime):
        return _ns(value)
    if isinstance(value, Mapping):
        return int(value.get("sec", 0)) * 1_000_000_000 + int(value.get("nsec", 0))
    nanoseconds = getattr(value, "nanoseconds", None)  # rclpy.duration.Duration
    return int(nanoseconds) if nanoseconds is not None else int(value)


def _one(spec: object) -> Qos:
    if isinstance(spec, Qos):
        return spec
    if isinstance(spec, TopicQos):
        return spec.to_rosbags()
    if isinstance(spec, str):
        try:
            return PRESETS[spec]
        except KeyError:
            raise ValueError(f"unknown QoS preset {spec!r}; use one of {sorted(PRESETS)}") from None
    if isinstance(spec, Mapping):
        if "deadline" in spec and isinstance(spec["deadline"], Mapping):
            return parse_qos([dict(spec)])[0]  # a rosbag2 v9 offered_qos_profiles entry

        def get(key: str, default: object) -> object:
            return spec.get(key, default)
    elif all(hasattr(spec, k) for k in ("history", "depth", "reliability", "durability")):

        def get(key: str, default: object) -> object:
            return getattr(spec, key, default)
    else:
        raise TypeError(f"cannot interpret {spec!r} as a QoS profile")
    return Qos(
        _policy(QosHistory, get("history", QosHistory.KEEP_LAST)),
        int(get("depth", 10)),
        _policy(QosReliability, get("reliability", QosReliability.RELIABLE)),
        _policy(QosDurability, get("durability", QosDurability.VOLATILE)),
        _time(_duration_ns(get("deadline", 0))),
        _time(_duration_ns(get("lifespan", 0))),
        _policy(QosLiveliness, get("liveliness", QosLiveliness.AUTOMATIC)),
        _time(_duration_ns(get("liveliness_lease_duration", 0))),
        bool(get("avoid_ros_namespace_conventions", False)),
    )


def to_qos_list(spec: QosSpec) -> list[Qos]:
    """Normalise any accepted QoS spec to the list of profiles rosbags stores for a topic."""
    if isinstance(spec, (str, Qos, TopicQos, Mapping)):
        return [_one(spec)]
    if isinstance(spec, Sequence):
        return [_one(item) for item in spec]
    return [_one(spec)]


def replay_qos(offered: Sequence[Qos]) -> TopicQos | None:
    """The profile to publish a recorded topic with, adapted from all recorded offers.

    Like rosbag2's player: RELIABLE only if every publisher offered RELIABLE, TRANSIENT_LOCAL
    only if every publisher offered it (so latched topics replay latched), KeepLast with the
    largest recorded depth. None when the bag recorded no QoS for the topic.
    """
    if not offered:
        return None
    profiles = [TopicQos.from_rosbags(q) for q in offered]
    all_reliable = all(p.reliability == "reliable" for p in profiles)
    all_latched = all(p.latched for p in profiles)
    return TopicQos(
        history="keep_last",
        depth=max(1, *(p.depth for p in profiles)),
        reliability="reliable" if all_reliable else "best_effort",
        durability="transient_local" if all_latched else "volatile",
        liveliness=profiles[0].liveliness,
    )
