"""Which drives and demonstrations the learner keeps out of learning, to judge its reward by
(the learner's ``holdout``; core.worlds.validation judges, and ``select=held_out`` picks among a
refit's fits by them). The draw is per drive (or demonstration), from the seed and its place in
the problem, so a live run and its offline replay hold out the same ones."""

from __future__ import annotations

from typing import Any

import numpy as np

from lirl_ros.core.engine.demos import END_GOAL
from lirl_ros.core.engine.goals import move_graph
from lirl_ros.core.worlds.validation import HeldOutDrive

__all__ = ["MAX_HELD_OUT", "Holdout"]

#: Held-out pieces kept per problem at most; a drive drawn beyond it is learned.
MAX_HELD_OUT = 10_000


class Holdout:
    """The held-out drives of the current problem (its pieces, as HeldOutDrive)."""

    def __init__(self, share: float, seed: int) -> None:
        self.share, self.seed = float(share), int(seed)
        self.forget()

    def forget(self) -> None:
        """A new problem: nothing held out, drives counted from zero."""
        self.drives = 0
        self.kept: list[HeldOutDrive] = []

    def takes(self, world: Any, pieces: list[tuple[np.ndarray, np.ndarray]],
              proficiency: float, goal: int | None = END_GOAL) -> bool:
        """Whether this drive (its pieces; one demonstration is one piece) is held out; if so
        its pieces are kept. Unlabelled ones (NaN proficiency) are always learned: a held-out
        likelihood needs the demonstrator's proficiency."""
        index, self.drives = self.drives, self.drives + 1
        if self.share <= 0.0 or not pieces or not np.isfinite(proficiency):
            return False
        if np.random.default_rng([self.seed, index, 0x401D]).random() >= self.share:
            return False
        if len(self.kept) + len(pieces) > MAX_HELD_OUT:
            return False
        successor = move_graph(world.mdp).successor
        self.kept += [HeldOutDrive.of(s, a, int(successor[s[-1], a[-1]]), proficiency, goal)
                      for s, a in pieces]
        return True
