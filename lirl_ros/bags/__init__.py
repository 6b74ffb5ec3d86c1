"""MCAP (rosbag2 layout) recording, reading and repair; pure Python, no rclpy.

Nodes hand BagWriter the serialized CDR bytes of raw subscriptions; replay gets raw bytes (to
publish) and decoded messages (for offline learning) back from read_bag. Where a bag's files
are and whether it is finished is layout.bag_state's answer; only repair (explicit, or into a
temporary copy by playback.open_for_replay) ever rewrites a bag.
"""

from .builders import demonstration_message, object_world_message, reward_grid_message
from .errors import BagError, BagInUseError, BagNotFoundError, NotABagError, UnfinishedBagError
from .layout import BagState, bag_state
from .qos import LATCHED, RELIABLE, TopicQos, replay_qos, to_qos_list
from .reader import BagInfo, BagMessage, BagReader, TopicSummary, bag_info, open_bag, read_bag
from .repair import RepairReport, repair_bag
from .typestore import (
    DEMONSTRATION,
    LEARNER_STATUS,
    MARKER_ARRAY,
    NAV_PATH,
    OBJECT_WORLD,
    OCCUPANCY_GRID,
    PATH_DEMONSTRATION,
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
    "MARKER_ARRAY",
    "NAV_PATH",
    "OBJECT_WORLD",
    "OCCUPANCY_GRID",
    "PATH_DEMONSTRATION",
    "RELIABLE",
    "REWARD_GRID",
    "BagError",
    "BagInUseError",
    "BagInfo",
    "BagMessage",
    "BagNotFoundError",
    "BagReader",
    "BagState",
    "BagWriter",
    "FlushInfo",
    "NotABagError",
    "RepairReport",
    "TopicQos",
    "TopicSummary",
    "UnfinishedBagError",
    "bag_info",
    "bag_state",
    "demonstration_message",
    "deserialize",
    "get_lirl_typestore",
    "new_message",
    "object_world_message",
    "open_bag",
    "read_bag",
    "repair_bag",
    "replay_qos",
    "reward_grid_message",
    "serialize",
    "to_qos_list",
]
