"""Topic names shared by every lirl_ros node (and by tests and tools), and each package topic's
type and offered QoS by name.

Plain data, no rclpy: offline replay, bag tools and the `lirl` parser name topics without
loading ROS. nodes.qos builds the QoS profiles (and KNOWN_TOPICS with them) from this.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lirl_ros.bags import typestore as types

__all__ = [
    "DEMONSTRATIONS_TOPIC",
    "GOAL_TOPIC",
    "LOCALISER_TOPIC",
    "MAP_LAYER_PREFIX",
    "MAP_TOPIC",
    "MAP_TRUE_REWARD_TOPIC",
    "MARKERS_TOPIC",
    "ODOMETRY_TOPIC",
    "PACKAGE_TOPICS",
    "PATH_DEMONSTRATIONS_TOPIC",
    "PATH_TOPIC",
    "REQUESTS_TOPIC",
    "REWARD_MAP_TOPIC",
    "COSTMAP_TOPIC",
    "REWARD_TOPIC",
    "STATUS_TOPIC",
    "TF_STATIC_TOPIC",
    "TF_TOPIC",
    "TRUE_REWARD_TOPIC",
    "WORLD_TOPIC",
    "Offered",
    "TopicSpec",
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
#: On a map: the learned cost map Nav2's static layer reads (0..99 free, 100 lethal), as
#: `lirl export` writes it.
COSTMAP_TOPIC = "lirl/costmap"
STATUS_TOPIC = "lirl/status"
#: An active learner's DemonstrationRequest (latched): where the next demonstrations start.
REQUESTS_TOPIC = "demonstration_requests"
#: A robot's own log (not package topics: tf2_msgs, nav_msgs and geometry_msgs types, found in
#: the graph by whoever records them). Relative like the rest, so a namespace moves them, as
#: Nav2's multi-robot setups remap /tf to tf; a driver in robot_log mode publishes all five.
TF_TOPIC = "tf"
TF_STATIC_TOPIC = "tf_static"
ODOMETRY_TOPIC = "odom"
LOCALISER_TOPIC = "amcl_pose"
GOAL_TOPIC = "goal_pose"


def absolute(topic: str, namespace: str = "/") -> str:
    """A relative topic name as it resolves in `namespace` (what bags and tools list)."""
    if topic.startswith("/"):
        return topic
    return f"{namespace.rstrip('/')}/{topic}"


#: The QoS a package topic's publishers offer, by the name of its nodes.qos profile:
#: latched (LATCHED), demonstrations (DEMONSTRATIONS_PUBLISHER), status (STATUS), viewer (VIEWER).
Offered = Literal["latched", "demonstrations", "status", "viewer"]


@dataclass(frozen=True)
class TopicSpec:
    """A package topic: its type ('pkg/msg/Name') and the QoS its publishers offer."""

    msgtype: str
    offered: Offered

    @property
    def latched(self) -> bool:
        """Whether a late subscriber gets the last sample (TRANSIENT_LOCAL, KeepLast(1))."""
        return self.offered == "latched"


#: Every package topic (recorder, replay, Foxglove bridge know their types and QoS from it).
PACKAGE_TOPICS: dict[str, TopicSpec] = {
    WORLD_TOPIC: TopicSpec(types.OBJECT_WORLD, "latched"),
    TRUE_REWARD_TOPIC: TopicSpec(types.REWARD_GRID, "latched"),
    DEMONSTRATIONS_TOPIC: TopicSpec(types.DEMONSTRATION, "demonstrations"),
    PATH_TOPIC: TopicSpec(types.NAV_PATH, "viewer"),
    REWARD_TOPIC: TopicSpec(types.REWARD_GRID, "latched"),
    REWARD_MAP_TOPIC: TopicSpec(types.OCCUPANCY_GRID, "latched"),
    COSTMAP_TOPIC: TopicSpec(types.OCCUPANCY_GRID, "latched"),
    STATUS_TOPIC: TopicSpec(types.LEARNER_STATUS, "status"),
    MARKERS_TOPIC: TopicSpec(types.MARKER_ARRAY, "latched"),
    # map worlds (nodes/map_sim.py, nodes/driver.py): the generator's layers by name
    MAP_TOPIC: TopicSpec(types.OCCUPANCY_GRID, "latched"),
    MAP_LAYER_PREFIX + "roughness": TopicSpec(types.OCCUPANCY_GRID, "latched"),
    MAP_LAYER_PREFIX + "preferred_lane": TopicSpec(types.OCCUPANCY_GRID, "latched"),
    MAP_TRUE_REWARD_TOPIC: TopicSpec(types.REWARD_GRID, "latched"),
    PATH_DEMONSTRATIONS_TOPIC: TopicSpec(types.PATH_DEMONSTRATION, "demonstrations"),
    # an active learner's requests (learner active_requests; lirl session --active)
    REQUESTS_TOPIC: TopicSpec(types.DEMONSTRATION_REQUEST, "latched"),
}
