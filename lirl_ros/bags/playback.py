"""What both replays (over DDS and offline) need from a bag: safe opening and recorded timing.

Replaying must never modify its input: an unfinished bag (recorder killed) is repaired into a
temporary copy, which is what gets read, and the warning says how to repair it for good. The
pacing helper maps recorded timestamps to wall-clock deadlines for a playback rate.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .errors import BagInUseError
from .reader import BagReader
from .repair import RepairReport, live_recorder, needs_repair, repair_bag, resolve_bag_dir

__all__ = ["OpenedBag", "Pacer", "add_replay_arguments", "open_for_replay"]

log = logging.getLogger(__name__)


@dataclass
class OpenedBag:
    """An open reader plus what had to be done to read the bag."""

    reader: BagReader
    path: Path  # the bag the user named
    repair: RepairReport | None = None  # set when an unfinished bag was repaired into a copy

    @property
    def note(self) -> str:
        """One line for the user when the bag was unfinished, else empty."""
        if self.repair is None:
            return ""
        return (
            f"{self.path}: unfinished recording ({self.repair.reason}); replaying the "
            f"{self.repair.recovered} messages it holds in complete chunks. "
            f"`lirl bag repair {self.path}` fixes the bag itself."
        )


@contextmanager
def open_for_replay(path: Path | str) -> Iterator[OpenedBag]:
    """Open a bag read-only; an unfinished one is repaired into a temporary copy first.

    Raises BagError (or a subclass) for missing paths, non-bags and bags being recorded.
    """
    bag = resolve_bag_dir(path)
    reason = needs_repair(bag)
    if reason is None:
        with BagReader(bag, auto_repair=False) as reader:
            yield OpenedBag(reader, bag)
        return
    if (pid := live_recorder(bag)) is not None:
        raise BagInUseError(bag, f"{reason}; still being recorded by process {pid}")
    scratch = Path(tempfile.mkdtemp(prefix="lirl-replay-"))
    try:
        report = repair_bag(bag, output=scratch / bag.name)
        with BagReader(scratch / bag.name, auto_repair=False) as reader:
            opened = OpenedBag(reader, bag, report)
            log.info("%s", opened.note)  # callers show the note to the user
            yield opened
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


class Pacer:
    """Wall-clock deadlines for recorded timestamps: rate 1 is real time, 0 as fast as possible.

    The first message is due at start(); message at recorded time t is due (t - t0) / rate
    seconds later. Deadlines are absolute, so slow publishing never accumulates drift.
    """

    def __init__(self, rate: float) -> None:
        if rate < 0:
            raise ValueError(f"rate must be >= 0, got {rate}")
        self.rate = float(rate)
        self._t0: int | None = None
        self._wall0 = 0.0

    def start(self, first_ns: int) -> None:
        self._t0 = int(first_ns)
        self._wall0 = time.monotonic()

    def due(self, stamp_ns: int) -> float:
        """Monotonic time at which the message recorded at stamp_ns is due."""
        if self._t0 is None:
            self.start(stamp_ns)
        if self.rate == 0:
            return self._wall0
        return self._wall0 + (int(stamp_ns) - self._t0) / 1e9 / self.rate

    def virtual_ns(self, now: float | None = None) -> int:
        """The recorded time that corresponds to a wall time (for /clock between messages)."""
        assert self._t0 is not None, "start() first"
        if self.rate == 0:
            return self._t0
        now = time.monotonic() if now is None else now
        return self._t0 + int((now - self._wall0) * self.rate * 1e9)


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    """The DDS replay options, shared by `replay` and `lirl replay` (argparse only: no rclpy)."""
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
        help="at the end, wait up to this long for reliable subscribers to acknowledge",
    )
    parser.add_argument(
        "--keep-alive", action="store_true",
        help="after the last message keep the publishers (latched topics) up until Ctrl-C",
    )
    parser.add_argument(
        "--progress", action=argparse.BooleanOptionalAction, default=None,
        help="progress bar (default: on for --offline, off over DDS)",
    )
