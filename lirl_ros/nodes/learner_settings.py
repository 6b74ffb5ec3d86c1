"""The learner node's own parameters, beside the learner's (core.online.config.LearnerConfig):
its timers, how it draws the reward, its active requests and the topics of a map world. Plain
data, no rclpy; docs/architecture.md's parameter tables are generated from both classes."""

from __future__ import annotations

import math
from dataclasses import dataclass

from lirl_ros.core.config import INT32_MAX, Settings, setting, settings_table
from lirl_ros.core.online.config import LearnerConfig
from lirl_ros.core.online.requests import POLICIES
from lirl_ros.nodes.topics import GOAL_TOPIC, MAP_TOPIC, MAP_TRUE_REWARD_TOPIC

__all__ = ["SAVE_ROOT", "LearnerNodeSettings", "parameter_tables"]

#: Where ~/save writes unless told (beside the `lirl` commands' own out/ directories).
SAVE_ROOT = "out/saved"


@dataclass(frozen=True)
class LearnerNodeSettings(Settings):
    """What only the node has: a clock, topics, publishers and a shutdown."""

    status_period: float = setting(1.0, "seconds between periodic lirl/status messages",
                                   low=0.01, high=3600.0, live=True)
    shutdown_timeout: float = setting(10.0, "seconds destroy_node waits for a running fit to "
                                      "finish", low=0.0, high=3600.0, live=True)
    reward_map_range: tuple[float, ...] = setting(
        (-10.0, 5.0), "[low, high]: the rewards drawn as 0 and 99 in lirl/reward_map "
        "(clipped), fixed so that colours compare across refits", live=True)
    active_requests: bool = setting(False, "after each refit, publish where the next "
                                    "demonstrations should start (demonstration_requests)",
                                    live=True)
    requests_per_refit: int = setting(4, "start cells per request", low=1, high=10_000,
                                      live=True)
    request_policy: str = setting("visit", "how starts are scored", choices=POLICIES)
    request_spread: int = setting(3, "least Chebyshev distance (cells) between two requested "
                                  "starts", low=1, high=INT32_MAX, live=True)
    request_horizon: int = setting(0, "steps the visit score looks ahead (0 = discounted to "
                                   "infinity)", low=0, high=100_000, live=True)
    request_proficiency: float = setting(math.nan, "the proficiency requested (NaN = any; the "
                                         "policy scores with the expert's)", low=-1.0,
                                         high=1.0, nan=True, live=True)
    map_topic: str = setting(MAP_TOPIC, "nav_msgs/OccupancyGrid map, latched (world_source "
                             "map)", nonempty=True)
    true_reward_topic: str = setting(MAP_TRUE_REWARD_TOPIC, "RewardGrid of a known true "
                                     "reward, for EVD only ('' = none; world_source map)")
    path_topics: tuple[str, ...] = setting((), "nav_msgs/Path drive topics (world_source map)",
                                           kind="strings")
    path_proficiencies: tuple[float, ...] = setting(
        (1.0,), "proficiency of each path topic, in order (extra ones unused)", low=-1.0,
        high=1.0)
    pose_topics: tuple[str, ...] = setting(
        (), "pose streams, one demonstrator each: nav_msgs/Odometry, geometry_msgs/"
        "PoseWithCovarianceStamped or PoseStamped (the type is the topic's), through tf and "
        "tf_static into the map's frame, cut into drives (world_source map)", kind="strings")
    pose_proficiencies: tuple[float, ...] = setting(
        (), "proficiency of each pose topic, exactly one each", low=-1.0, high=1.0,
        kind="floats")
    goal_topic: str = setting(GOAL_TOPIC, "geometry_msgs/PoseStamped goals: each ends the "
                              "drive under way of every pose stream ('' = none)")
    save_root: str = setting(SAVE_ROOT, "directory ~/save writes under, resolved once at "
                             "start-up (relative: from the working directory); a relative "
                             "request path is taken from it, one resolving outside it (an "
                             "absolute path elsewhere, '..', a symlink) is refused",
                             nonempty=True)

    def __post_init__(self) -> None:
        super().__post_init__()
        low_high = self.reward_map_range
        if len(low_high) != 2 or not low_high[0] < low_high[1]:
            raise ValueError(f"reward_map_range must be [low, high] with low < high, got "
                             f"{list(low_high)}")
        if len(self.pose_proficiencies) != len(self.pose_topics):
            raise ValueError(f"pose_proficiencies needs exactly one value per pose topic "
                             f"({len(self.pose_topics)}), got {len(self.pose_proficiencies)}")
        if len(set(self.pose_topics)) != len(self.pose_topics):
            raise ValueError(f"pose_topics has a topic twice: {list(self.pose_topics)}")
        if len(self.path_proficiencies) < len(self.path_topics):
            raise ValueError(f"path_proficiencies needs one value per path topic "
                             f"({len(self.path_topics)}), got {len(self.path_proficiencies)}")

    @property
    def poses(self) -> dict[str, float]:
        """Pose topic -> the proficiency of its drives."""
        return dict(zip(self.pose_topics, self.pose_proficiencies))

    @property
    def drives(self) -> dict[str, float]:
        """Path topic -> the proficiency of its drives."""
        return dict(zip(self.path_topics, self.path_proficiencies))


def parameter_tables() -> str:
    """The learner node's parameters as docs/architecture.md shows them."""
    return ("Learning (`LearnerConfig`, also the flags of `lirl replay --offline` and "
            "`lirl session`):\n\n" + settings_table(LearnerConfig, live=True)
            + "\nThe node's own (`LearnerNodeSettings`):\n\n"
            + settings_table(LearnerNodeSettings, live=True))
