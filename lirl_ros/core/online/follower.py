"""Following a learner's DemonstrationRequests: which cell the next demonstration starts at.

The demonstrator and the driver take the latest request for a world and start their next
demonstrations at its cells in turn, round and round until the next request. Plain logic on
decoded messages (core.io.messages), so it is tested without ROS.
"""

from __future__ import annotations

import threading
from typing import Any

import numpy as np

from lirl_ros.core.io.messages import request_from_msg

__all__ = ["RequestFollower"]


class RequestFollower:
    """The latest DemonstrationRequest for a world, handed out one start cell at a time (in
    turn, round and round until the next request). Thread-safe: requests arrive in one
    callback, starts are taken in another."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.world_id = ""
        self.request_id = ""
        self.cells = np.zeros(0, dtype=np.int64)
        self.answered = 0  # demonstrations that answered the current request
        self.received = 0  # requests taken

    def receive(self, msg: Any, world_id: str, n_states: int | None) -> str:
        """Take a request message; returns why it was refused ('' when taken). With n_states
        None (no world yet) its cells are checked later, by next_start."""
        try:
            request = request_from_msg(msg)
        except (ValueError, TypeError) as error:
            return f"unusable: {error}"
        if n_states is not None and request.cells.size and (
                request.cells.min() < 0 or request.cells.max() >= n_states):
            return f"{request.request_id[:64]!r} names a cell outside the world"
        with self._lock:
            self.world_id, self.request_id = request.world_id, request.request_id
            self.cells = request.cells
            self.answered = 0
            self.received += 1
        return ""

    def next_start(self, world_id: str, n_states: int) -> tuple[str, int] | None:
        """(request id, start cell) for the next demonstration in world_id, or None. A request
        whose cells do not fit this world (it came before the world) is dropped here."""
        with self._lock:
            if not self.cells.size or self.world_id != world_id:
                return None
            if self.cells.min() < 0 or self.cells.max() >= n_states:
                self.cells = np.zeros(0, dtype=np.int64)
                return None
            cell = int(self.cells[self.answered % len(self.cells)])
            self.answered += 1
            return self.request_id, cell
