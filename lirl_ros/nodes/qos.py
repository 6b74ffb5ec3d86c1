"""QoS profiles shared by every lirl_ros node (and by tests and tools); topic names and types
are in nodes.topics (no rclpy).

Latched topics follow REP-2003 (KeepLast(1), RELIABLE, TRANSIENT_LOCAL) on both sides, so a
node that starts late still gets the current world and the current reward.

Demonstrations are a stream that must not lose samples. On this rmw (Fast DDS) a reliable
*KEEP_LAST* reader drops its oldest unread samples whenever its callbacks fall behind by more
than its depth, whatever the writer does; only a KEEP_ALL reader pushes back on the writer
(it withholds acknowledgements, so a KEEP_ALL writer keeps and re-sends). Hence the learner
subscribes KEEP_ALL, and demonstrators publish KeepLast(1000): a deep buffer for bursts that
still bounds a demonstrator's memory if nobody reads (docs/architecture.md, "QoS").
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lirl_ros.nodes.topics import PACKAGE_TOPICS, Offered

__all__ = [
    "DEMONSTRATIONS_PUBLISHER",
    "DEMONSTRATIONS_SUBSCRIBER",
    "KNOWN_TOPICS",
    "LATCHED",
    "OFFERED",
    "POSE_SUBSCRIBER",
    "ROBOT_STREAM",
    "STATUS",
    "TF",
    "TF_STATIC",
    "VIEWER",
    "KnownTopic",
]


def _profile(history: HistoryPolicy, depth: int, durability: DurabilityPolicy) -> QoSProfile:
    """Every lirl_ros topic is RELIABLE (a robot's pose topics are read best effort); they
    differ in history and durability."""
    return QoSProfile(history=history, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


#: World, true reward, learned reward and reward map: the last sample reaches late joiners.
LATCHED = _profile(HistoryPolicy.KEEP_LAST, 1, DurabilityPolicy.TRANSIENT_LOCAL)
#: Demonstrators' side of /demonstrations: reliable with room for long bursts.
DEMONSTRATIONS_PUBLISHER = _profile(HistoryPolicy.KEEP_LAST, 1000, DurabilityPolicy.VOLATILE)
#: Learner's side of /demonstrations: KEEP_ALL, so a slow learner throttles instead of dropping
#: (the depth is ignored with KEEP_ALL; kept so the profile prints sensibly).
DEMONSTRATIONS_SUBSCRIBER = _profile(HistoryPolicy.KEEP_ALL, 1000, DurabilityPolicy.VOLATILE)
#: /lirl/status: a reliable stream; only the latest matters.
STATUS = _profile(HistoryPolicy.KEEP_LAST, 10, DurabilityPolicy.VOLATILE)
#: /demonstrations/path: for viewers (RViz, Foxglove) only.
VIEWER = _profile(HistoryPolicy.KEEP_LAST, 10, DurabilityPolicy.VOLATILE)

#: tf as tf2_ros's listener (and its broadcaster) use it.
TF = _profile(HistoryPolicy.KEEP_LAST, 100, DurabilityPolicy.VOLATILE)
#: tf_static as tf2_ros's listener uses it (its static broadcaster offers LATCHED).
TF_STATIC = _profile(HistoryPolicy.KEEP_LAST, 100, DurabilityPolicy.TRANSIENT_LOCAL)
#: A learner's pose and goal topics: best effort matches reliable and best-effort publishers.
POSE_SUBSCRIBER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
#: A driver's odometry, localiser pose and goals (robot_log mode), as a robot's stack offers.
ROBOT_STREAM = _profile(HistoryPolicy.KEEP_LAST, 100, DurabilityPolicy.VOLATILE)

#: The profile each name of topics.Offered stands for.
OFFERED: dict[Offered, QoSProfile] = {
    "latched": LATCHED,
    "demonstrations": DEMONSTRATIONS_PUBLISHER,
    "status": STATUS,
    "viewer": VIEWER,
}


@dataclass(frozen=True)
class KnownTopic:
    """A package topic: its type and the QoS its publishers offer (Fast DDS hides depth)."""

    msgtype: str
    offered: QoSProfile


#: topics.PACKAGE_TOPICS with their offered profiles (recorder, replay, Foxglove bridge).
KNOWN_TOPICS: dict[str, KnownTopic] = {
    name: KnownTopic(spec.msgtype, OFFERED[spec.offered]) for name, spec in PACKAGE_TOPICS.items()
}
