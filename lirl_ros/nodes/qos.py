"""Topic names and QoS profiles shared by every lirl_ros node (and by tests and tools).

Latched topics follow REP-2003 (KeepLast(1), RELIABLE, TRANSIENT_LOCAL) on both sides, so a
node that starts late still gets the current world and the current reward.

Demonstrations are a stream that must not lose samples. On this rmw (Fast DDS) a reliable
*KEEP_LAST* reader drops its oldest unread samples whenever its callbacks fall behind by more
than its depth, whatever the writer does; only a KEEP_ALL reader pushes back on the writer
(it withholds acknowledgements, so a KEEP_ALL writer keeps and re-sends). Hence the learner
subscribes KEEP_ALL, and demonstrators publish KeepLast(1000): a deep buffer for bursts that
still bounds a demonstrator's memory if nobody reads (measured: docs/architecture.md,
"QoS").
"""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from lirl_ros.bags import typestore as types

__all__ = [
    "DEMONSTRATIONS_PUBLISHER",
    "KNOWN_TOPICS",
    "KnownTopic",
    "DEMONSTRATIONS_SUBSCRIBER",
    "DEMONSTRATIONS_TOPIC",
    "LATCHED",
    "MAP_LAYER_PREFIX",
    "MARKERS_TOPIC",
    "MAP_TOPIC",
    "MAP_TRUE_REWARD_TOPIC",
    "PATH_DEMONSTRATIONS_TOPIC",
    "PATH_TOPIC",
    "REQUESTS_TOPIC",
    "REWARD_MAP_TOPIC",
    "REWARD_TOPIC",
    "STATUS",
    "STATUS_TOPIC",
    "TRUE_REWARD_TOPIC",
    "WORLD_TOPIC",
    "VIEWER",
    "absolute",
]

#: Relative names: a node's namespace (``--ros-args -r __ns:=/robot1``) moves all of them.
WORLD_TOPIC = "objectworld/world"
TRUE_REWARD_TOPIC = "objectworld/true_reward"
MARKERS_TOPIC = "objectworld/markers"
DEMONSTRATIONS_TOPIC = "demonstrations"
PATH_TOPIC = "demonstrations/path"
PATH_DEMONSTRATIONS_TOPIC = "path_demonstrations"
MAP_TOPIC = "map"
#: map_sim's layers are MAP_LAYER_PREFIX + name; its hidden true reward, for EVD only.
MAP_LAYER_PREFIX = "map_layers/"
MAP_TRUE_REWARD_TOPIC = "map_sim/true_reward"
REWARD_TOPIC = "lirl/reward"
REWARD_MAP_TOPIC = "lirl/reward_map"
STATUS_TOPIC = "lirl/status"
#: An active learner's DemonstrationRequest (latched): where the next demonstrations start.
REQUESTS_TOPIC = "demonstration_requests"


def absolute(topic: str, namespace: str = "/") -> str:
    """A relative topic name as it resolves in `namespace` (what bags and tools list)."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


def _profile(history: HistoryPolicy, depth: int, durability: DurabilityPolicy) -> QoSProfile:
    """Every lirl_ros topic is RELIABLE; they differ in history and durability."""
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


@dataclass(frozen=True)
class KnownTopic:
    """A package topic: its type and the QoS its publishers offer (Fast DDS hides depth)."""

    msgtype: str
    offered: QoSProfile


KNOWN_TOPICS: dict[str, KnownTopic] = {
    WORLD_TOPIC: KnownTopic(types.OBJECT_WORLD, LATCHED),
    TRUE_REWARD_TOPIC: KnownTopic(types.REWARD_GRID, LATCHED),
    DEMONSTRATIONS_TOPIC: KnownTopic(types.DEMONSTRATION, DEMONSTRATIONS_PUBLISHER),
    PATH_TOPIC: KnownTopic(types.NAV_PATH, VIEWER),
    REWARD_TOPIC: KnownTopic(types.REWARD_GRID, LATCHED),
    REWARD_MAP_TOPIC: KnownTopic(types.OCCUPANCY_GRID, LATCHED),
    STATUS_TOPIC: KnownTopic(types.LEARNER_STATUS, STATUS),
    MARKERS_TOPIC: KnownTopic(types.MARKER_ARRAY, LATCHED),
    # map worlds (nodes/map_sim.py, nodes/driver.py): the generator's layers by name
    MAP_TOPIC: KnownTopic(types.OCCUPANCY_GRID, LATCHED),
    MAP_LAYER_PREFIX + "roughness": KnownTopic(types.OCCUPANCY_GRID, LATCHED),
    MAP_LAYER_PREFIX + "preferred_lane": KnownTopic(types.OCCUPANCY_GRID, LATCHED),
    MAP_TRUE_REWARD_TOPIC: KnownTopic(types.REWARD_GRID, LATCHED),
    PATH_DEMONSTRATIONS_TOPIC: KnownTopic(types.PATH_DEMONSTRATION, DEMONSTRATIONS_PUBLISHER),
    # an active learner's requests (learner active_requests; lirl session --active)
    REQUESTS_TOPIC: KnownTopic(types.DEMONSTRATION_REQUEST, LATCHED),
}
