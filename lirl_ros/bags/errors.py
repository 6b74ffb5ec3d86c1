"""Errors of the bag layer: one base class so callers (CLI, replay) catch a single type."""

from __future__ import annotations

from pathlib import Path


class BagError(Exception):
    """A bag could not be written, read or repaired; the message names the path and problem."""

    def __init__(self, path: Path | str, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class BagNotFoundError(BagError):
    """The path does not exist."""


class NotABagError(BagError):
    """The path exists but holds no rosbag2/MCAP recording (or the file is not MCAP)."""


class UnfinishedBagError(BagError):
    """The recording was not closed (no MCAP footer or no metadata.yaml) and was not repaired."""


class BagInUseError(BagError):
    """A live recorder on this host still writes the bag; repairing it now would race it."""
