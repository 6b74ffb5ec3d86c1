"""Topic names and QoS profiles shared by every lirl_ros node (and by tests and tools).

Latched topics follow REP-2003 (KeepLast(1), RELIABLE, TRANSIENT_LOCAL) on both sides, so a
node that starts late still gets the current world and the current reward.

Demonstrations are a stream that must not lose samples. On this rmw (Fast DDS) a reliable
*KEEP_LAST* reader drops its oldest unread samples whenever its callbacks fall behind by more
than its depth, whatever the writer does; only a KEEP_ALL reader pushes back on the writer
(it withholds acknowledgements, so a KEEP_ALL writer keeps and re-sends). Hence the learner
subscribes KEEP_ALL, and demonstrators publish KeepLast(1000): a deep buffer for bursts that
still bounds a demonstrator's memory if nobody reads. (Measured: 10,000 as-fast-as-possible
demonstrations from another process all arrive with a KEEP_ALL reader; with a KeepLast(1000)
reader about a third do.)
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    "DEMONSTRATIONS_PUBLISHER",
    "DEMONSTRATIONS_SUBSCRIBER",
    "DEMONSTRATIONS_TOPIC",
    "LATCHED",
    "PATH_TOPIC",
    "REWARD_MAP_TOPIC",
    "REWARD_TOPIC",
    "STATUS",
    "STATUS_TOPIC",
    "TRUE_REWARD_TOPIC",
    "WORLD_TOPIC",
    "VIEWER",
]

WORLD_TOPIC = "/objectworld/world"
TRUE_REWARD_TOPIC = "/objectworld/true_reward"
DEMONSTRATIONS_TOPIC = "/demonstrations"
PATH_TOPIC = "/demonstrations/path"
REWARD_TOPIC = "/lirl/reward"
REWARD_MAP_TOPIC = "/lirl/reward_map"
STATUS_TOPIC = "/lirl/status"

#: World, true reward, learned reward and reward map: the last sample reaches late joiners.
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

#: Demonstrators' side of /demonstrations: reliable with room for long bursts.
DEMONSTRATIONS_PUBLISHER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: Learner's side of /demonstrations: KEEP_ALL, so a slow learner throttles instead of dropping.
DEMONSTRATIONS_SUBSCRIBER = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,  # ignored with KEEP_ALL; kept so the profile prints sensibly
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /lirl/status: a reliable stream; only the latest matters.
STATUS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

#: /demonstrations/path: for viewers (RViz, Foxglove) only.
VIEWER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
