"""The current world's true reward, for EVD only: the world's own, or one a message gave (one
for a world not yet seen waits for it), and the EVD reference solved once per truth.

Thread-safe on its own lock; the EVD reference is solved outside it (seconds on a big world),
so a refit's EVD never holds up the inputs.
"""

from __future__ import annotations

import math
import threading

import numpy as np

from lirl_ros.core.engine.evd import EVDReference
from lirl_ros.core.worlds.world import World, start_distribution

__all__ = ["TrueReward"]


class TrueReward:
    """The truth of the learner's current world and the EVD of a reward against it."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._world: World | None = None
        self.reward: np.ndarray | None = None
        self.given = False  # a true reward message for this world was applied
        self._pending: tuple[str, np.ndarray] | None = None  # for a world not yet seen
        self._reference: EVDReference | None = None  # of `reward`, built on first use

    def enter(self, world: World) -> None:
        """A new world: its own truth, or the one that came for it earlier."""
        with self._lock:
            self._world = world
            truth = world.true_reward
            self.reward = None if truth is None else np.array(truth, dtype=np.float64)
            self.given, self._reference = False, None
            pending, self._pending = self._pending, None
        if pending is not None:
            if pending[0] == world.world_id:
                self.set(pending[1], pending[0])
            else:
                self._pending = pending

    def set(self, reward: np.ndarray, world_id: str) -> str | None:
        """Use a true reward; returns why it was refused, or None. One for another world is
        kept until that world comes."""
        reward = np.asarray(reward, dtype=np.float64)
        with self._lock:
            world = self._world
            if world is None or world_id != world.world_id:
                self._pending = (world_id, reward)
                return None
            if reward.shape != (world.n_states,) or not np.all(np.isfinite(reward)):
                return "true reward has the wrong size or non-finite values"
            self.reward, self.given, self._reference = reward, True, None
            return None

    def current(self) -> tuple[np.ndarray | None, bool]:
        """(the truth, whether a message gave it), read together."""
        with self._lock:
            return self.reward, self.given

    def evd(self, world: World, reward: np.ndarray,
            truth: np.ndarray | None) -> tuple[float, float]:
        """(hard, soft) EVD of a reward learned on `world` against `truth` (this one's truth
        when the refit was accepted); NaN without one."""
        if truth is None:
            return math.nan, math.nan
        with self._lock:
            reference = self._reference if self.reward is truth else None
        if reference is None:  # solved outside the lock, kept for the next refit
            reference = EVDReference(world.mdp, truth, start=start_distribution(world))
            with self._lock:
                if self.reward is truth:
                    self._reference = reference
        value = reference.of(reward)
        return value.hard, value.soft
