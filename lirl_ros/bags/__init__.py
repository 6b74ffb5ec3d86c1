"""MCAP (rosbag2 layout) recording, reading and repair; pure Python, no rclpy.

Nodes hand BagWriter the serialized CDR bytes of raw subscriptions; replay gets raw bytes (to
publish) and decoded messages (for offline learning) back from read_bag.
"""

from .convert import (
    DemonstrationData,
    ObjectWorldData,
    RewardGridData,
    demonstration_from_msg,
    demonstration_to_msg,
    object_world_from_msg,
    object_world_to_msg,
    reward_grid_from_msg,
    reward_grid_to_msg,
)
from .errors import BagError, BagInUseError, BagNotFoundError, NotABagError, UnfinishedBagError
from .qos import LATCHED, RELIABLE, TopicQos, replay_qos, to_qos_list
from .reader import BagInfo, BagMessage, BagReader, TopicSummary, bag_info, open_bag, read_bag
from .repair import RepairReport, needs_repair, repair_bag
from .typestore import (
    DEMONSTRATION,
    LEARNER_STATUS,
    NAV_PATH,
    OBJECT_PLACEMENT,
    OBJECT_WORLD,
    OCCUPANCY_GRID,
    REWARD_GRID,
    deserialize,
    get_lirl_typestore,
    new_message,
    serialize,
)
from .writer import BagWriter, FlushInfo

__all__ = [
    "DEMONSTRATION",
    "LATCHED",
    "LEARNER_STATUS",
    "NAV_PATH",
    "OBJECT_PLACEMENT",
    "OBJECT_WORLD",
    "OCCUPANCY_GRID",
    "RELIABLE",
    "REWARD_GRID",
    "BagError",
    "BagInUseError",
    "BagInfo",
    "BagMessage",
    "BagNotFoundError",
    "BagReader",
    "BagWriter",
    "DemonstrationData",
    "FlushInfo",
    "NotABagError",
    "ObjectWorldData",
    "RepairReport",
    "RewardGridData",
    "TopicQos",
    "TopicSummary",
    "UnfinishedBagError",
    "bag_info",
    "demonstration_from_msg",
    "demonstration_to_msg",
    "deserialize",
    "get_lirl_typestore",
    "needs_repair",
    "new_message",
    "object_world_from_msg",
    "object_world_to_msg",
    "open_bag",
    "read_bag",
    "repair_bag",
    "replay_qos",
    "reward_grid_from_msg",
    "reward_grid_to_msg",
    "serialize",
    "to_qos_list",
]
