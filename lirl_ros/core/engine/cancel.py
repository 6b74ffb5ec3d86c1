"""Stopping a fit from another thread: a world change, a reset or a shutdown must not wait for
a fit of a problem nobody wants any more.

The one MDP engine checks the calling thread's token at every Bellman backup
(``MDP.soft_q``), so every algorithm stops within one backup, without a flag in each optimiser.
A fit runs ``with cancellable(event):``; setting the event from another thread makes its next
backup raise FitCancelled. Threads without a token (every other caller) never stop.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["FitCancelled", "cancellable", "check_cancelled"]

_current = threading.local()


class FitCancelled(Exception):
    """The fit was asked to stop (its result would have been dropped anyway)."""


@contextmanager
def cancellable(event: threading.Event) -> Iterator[None]:
    """Within the block, this thread's engine calls stop once `event` is set."""
    previous = getattr(_current, "event", None)
    _current.event = event
    try:
        yield
    finally:
        _current.event = previous


def check_cancelled() -> None:
    """Raise FitCancelled when this thread's fit was asked to stop."""
    event = getattr(_current, "event", None)
    if event is not None and event.is_set():
        raise FitCancelled("the fit was cancelled")
