"""What both replays (over DDS and offline) need from a bag: safe opening, a check of its
messages against today's types, and recorded timing.

Replaying must never modify its input: an unfinished bag (recorder killed) is repaired into a
temporary copy, which is what gets read, and the warning says how to repair it for good. A bag
older than today's message types is read as it is, and OpenedBag.today_types says which
messages a live subscriber could not decode (bags.compat). The pacing helper maps recorded
timestamps to wall-clock deadlines for a playback rate.
"""

from __future__ import annotations

import logging
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from .compat import TodayTypes
from .errors import UnfinishedBagError
from .reader import BagReader
from .repair import RepairReport, repair_state

__all__ = ["OpenedBag", "Pacer", "open_for_replay"]

log = logging.getLogger(__name__)


@dataclass
class OpenedBag:
    """An open reader plus what had to be done to read the bag."""

    reader: BagReader
    path: Path  # the bag the user named
    repair: RepairReport | None = None  # set when an unfinished bag was repaired into a copy

    @property
    def note(self) -> str:
        """What the user must know about the bag read: unfinished, damaged chunks skipped."""
        lines = []
        if self.repair is not None:
            damaged = self.repair.damaged
            skipped = (f", skipping {len(damaged)} damaged part(s) "
                       f"({self.repair.bytes_skipped} bytes)" if damaged else "")
            lines.append(
                f"{self.path}: unfinished recording ({self.repair.reason}); replaying the "
                f"{self.repair.recovered} messages it holds in intact chunks{skipped}. "
                f"`lirl bag repair {self.path}` fixes the bag itself."
            )
        damage = self.reader.damage()
        if damage:
            lost = sum(self.reader.lost.values())
            lines.append(f"{self.path}: damaged bag; {lost} messages in unreadable chunks "
                         f"skipped ({'; '.join(damage)}). `lirl bag repair {self.path}` keeps "
                         "every intact chunk.")
        return "\n".join(lines)

    def today_types(self, consequence: str) -> TodayTypes:
        """The check of this bag's messages against today's types, for one replay of it;
        ``consequence`` tells the warning what the replay does with a message that fails."""
        return TodayTypes(self.reader, self.path, consequence)


@contextmanager
def open_for_replay(path: Path | str) -> Iterator[OpenedBag]:
    """Open a bag read-only; an unfinished one is repaired into a temporary copy first.

    The reader asks whether the bag is finished (and refuses it while a recorder writes it);
    only its UnfinishedBagError leads here to the copy. Raises BagError (or a subclass) for
    missing paths, non-bags and bags being recorded.
    """
    reader = BagReader(path)
    try:
        reader.open()
    except UnfinishedBagError:
        pass
    else:
        with reader:
            yield OpenedBag(reader, reader.bag)
        return
    state = reader.state
    assert state is not None  # open() read it before refusing the bag
    bag = state.path
    scratch = Path(tempfile.mkdtemp(prefix="lirl-replay-"))
    try:
        report = repair_state(state, output=scratch / bag.name)
        with BagReader(scratch / bag.name) as reader:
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

