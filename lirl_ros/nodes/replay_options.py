"""The DDS replay's command-line options, without rclpy.

Both the `replay` console script (nodes/replay.py) and `lirl replay` (commands/bags.py) build
their parsers from here; keeping rclpy out means `lirl --help` and every other `lirl` command
do not load rclpy just to define arguments.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_replay_arguments"]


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
