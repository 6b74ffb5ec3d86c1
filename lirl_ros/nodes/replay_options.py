"""The replay's command-line options, without rclpy: over DDS, and offline into the learner.

Both the `replay` console script (nodes/replay.py) and `lirl replay` (commands/bags.py) build
their parsers from here; keeping rclpy out means `lirl --help` and every other `lirl` command
do not load rclpy just to define arguments. The offline flags are the learner's settings
(core.online.config.LearnerConfig), one flag per setting, so a live run's parameters can be
replayed offline as they were.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

from lirl_ros.core.config import add_setting_flags, flat_settings
from lirl_ros.core.online.config import LearnerConfig
from lirl_ros.core.robotlog.drives import DriveRules
from lirl_ros.core.worlds.mapinput import MapSpec

__all__ = ["OFFLINE_DEFAULTS", "add_offline_arguments", "add_replay_arguments"]

#: Offline replay's learner settings where they differ from the learner node's: no clock
#: trigger unless one is asked for, so a replay's refits come by count alone.
OFFLINE_DEFAULTS: dict[str, Any] = {"refit_period": 0.0}
#: The share of drives `lirl evaluate` holds out unless --holdout says otherwise.
EVALUATE_HOLDOUT = 0.25
#: The settings of the map group (--world map): the map, and how a robot's log becomes drives.
MAP_SETTINGS = ("world_source", *(f.name for f in dataclasses.fields(MapSpec)),
                *(f.name for f in dataclasses.fields(DriveRules)))


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    """The DDS replay options: this console script's, which `lirl replay` extends."""
    parser.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or its .mcap)")
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument(
        "--rate", type=float, default=1.0,
        help="playback rate: 1.0 recorded timing, 2.0 twice as fast, 0 as fast as possible",
    )
    speed.add_argument("--fast", action="store_true", help="as fast as possible (--rate 0)")
    parser.add_argument(
        "--topics", nargs="+", metavar="TOPIC", default=None,
        help="replay only these topics (default: every topic in the bag)",
    )
    parser.add_argument(
        "--remap", action="append", default=[], metavar="/FROM:=/TO",
        help="publish a recorded topic under another name (repeatable)",
    )
    parser.add_argument(
        "--latched", nargs="+", default=[], metavar="TOPIC",
        help="publish these (output) topics latched whatever the bag says; without recorded "
        "QoS, the package's latched topics and ObjectWorld topics are latched anyway",
    )
    parser.add_argument(
        "--clock", action="store_true",
        help="also publish /clock (rosgraph_msgs/Clock) with the recorded time, for use_sim_time",
    )
    parser.add_argument("--clock-hz", type=float, default=50.0,
                        help="/clock rate while waiting between messages (default 50)")
    parser.add_argument(
        "--wait-for-subscribers", type=float, default=5.0, metavar="SECONDS",
        help="before starting, wait up to this long for every topic to have a subscriber",
    )
    parser.add_argument("--queue-depth", type=int, default=1000,
                        help="KeepLast depth of replayed streams (latched topics keep theirs)")
    parser.add_argument(
        "--ack-timeout", type=float, default=5.0, metavar="SECONDS",
        help="at the end, wait up to this long (at least 3.5 s: Fast DDS heartbeats every 3 s; "
        "0 = do not wait) for reliable subscribers to acknowledge; exit 1 if they do not",
    )
    parser.add_argument(
        "--keep-alive", action="store_true",
        help="after the last message keep the publishers (latched topics) up until Ctrl-C",
    )
    parser.add_argument(
        "--progress", action=argparse.BooleanOptionalAction, default=None,
        help="progress bar (default: on for --offline, off over DDS)",
    )


def add_offline_arguments(parser: argparse.ArgumentParser, *, evaluate: bool = False) -> None:
    """`lirl replay --offline`'s options: every learner setting, and what feeds the learner
    (evaluate: `lirl evaluate`'s, always offline, EVALUATE_HOLDOUT of the drives held out)."""
    from lirl_ros.core.algorithms.registry import ALGORITHMS

    offline = parser.add_argument_group("the learner" if evaluate else "offline replay (--offline)")
    if not evaluate:
        offline.add_argument("--offline", action="store_true",
                             help="no DDS: straight into the learner core, deterministic")
    defaults = {**OFFLINE_DEFAULTS, **({"holdout": EVALUATE_HOLDOUT} if evaluate else {})}
    add_setting_flags(offline, LearnerConfig, skip=("options", *MAP_SETTINGS),
                      defaults=defaults, choices={"algorithm": tuple(ALGORITHMS)})
    offline.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                         help="algorithm option, e.g. scheme=single (repeatable)")
    offline.add_argument("--no-refit", action="store_true",
                         help="no fits at all: validate and count only (ingestion speed)")
    offline.add_argument("--out", type=Path, default=None,
                         help="where evd.csv, evd.png and reward.npy go "
                         "(default out/replay-<bag name>)")
    offline.add_argument("--no-plot", action="store_true", help="skip the figures")
    maps = parser.add_argument_group("offline replay of map worlds (--offline --world map)")
    add_setting_flags(maps, LearnerConfig,
                      skip=tuple(n for n, _ in flat_settings(LearnerConfig)
                                 if n not in MAP_SETTINGS))
    maps.add_argument("--map-topic", default="/map", help="the map's topic (default /map)")
    maps.add_argument("--path-topic", action="append", default=[], metavar="TOPIC=PROFICIENCY",
                      help="a nav_msgs/Path topic of drives and their proficiency, e.g. "
                      "/good_drives=1.0 (repeatable); PathDemonstration topics are used anyway")
    maps.add_argument("--pose-topic", action="append", default=[], metavar="TOPIC=PROFICIENCY",
                      help="a pose stream (nav_msgs/Odometry, geometry_msgs/"
                      "PoseWithCovarianceStamped or PoseStamped) of one demonstrator and its "
                      "proficiency, e.g. /odom=1.0 (repeatable): through the bag's tf and "
                      "tf_static into the map's frame, cut into drives")
    maps.add_argument("--goal-topic", default="/goal_pose",
                      help="geometry_msgs/PoseStamped goals that end drives (default "
                      "/goal_pose where the bag has it; '' for none)")
