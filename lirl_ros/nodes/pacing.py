"""What the demonstrator and the driver share: a timer at their `rate` parameter that a session
can stop and resume from another thread."""

from __future__ import annotations

import threading

from rclpy.node import Node
from rclpy.timer import Timer

from lirl_ros.nodes.params import value

__all__ = ["Paced"]


class Paced(Node):
    """Calls `_tick` `rate` times a second until stop(); subclasses set `_pace_lock` (the lock
    their ticks hold) and call `_make_timer()` once their state exists."""

    _timer: Timer | None = None
    _stopped: bool = False
    _pace_lock: threading.Lock

    def _tick(self) -> None:
        raise NotImplementedError

    def _make_timer(self) -> None:
        """A timer at the current rate (after a rate change, or start())."""
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if not self._stopped:
            self._timer = self.create_timer(1.0 / float(value(self, "rate")), self._tick)

    def stop(self) -> None:
        """Publish no more until start(); the node stays up (a session's start and end).

        Safe from another thread: once it returns no tick publishes, so `published` is final.
        """
        with self._pace_lock:
            self._stopped = True
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None

    def start(self) -> None:
        """Resume publishing after stop()."""
        self._stopped = False
        self._make_timer()
