"""Expected value difference, exactly as Levine's toolkit computes it (REFERENCE.md).

EVD = value(optimal policy of the true reward) - value(optimal policy of the learned reward),
both evaluated on the true reward with the discounted occupancy from a uniform start (over
every state, or over the free cells of a world with blocked ones: ``start``). The soft variant
uses the MaxEnt policies of the two rewards instead of the deterministic optimal ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lirl_ros.core.engine.mdp import MDP

__all__ = ["EVDReference", "EVDResult", "expected_value_difference", "evd", "uniform_start"]


def uniform_start(n_states: int, blocked: np.ndarray | None = None) -> np.ndarray:
    """The uniform start distribution, over the states not blocked (all when None)."""
    if blocked is None:
        return np.full(n_states, 1.0 / n_states)
    free = ~np.asarray(blocked, dtype=bool)
    if free.shape != (n_states,) or not free.any():
        raise ValueError("blocked must be a (S,) mask that leaves at least one state free")
    return free / float(free.sum())


@dataclass(frozen=True)
class EVDResult:
    hard: float
    soft: float
    optimal_value: float
    learned_value: float


class EVDReference:
    """The true reward's side of the EVD (its optimal hard and soft values), solved once.

    A learner that scores every refit against the same truth keeps one of these: each EVD
    then solves only the learned reward (the true side was about half the cost of a call).
    """

    def __init__(
        self, mdp: MDP, true_reward: np.ndarray, tol: float = 1e-10,
        start: np.ndarray | None = None,
    ) -> None:
        self.mdp = mdp
        self.true_reward = np.asarray(true_reward, dtype=np.float64)
        if self.true_reward.shape != (mdp.n_states,):
            raise ValueError(f"rewards must have shape ({mdp.n_states},)")
        self.tol = tol
        self.start = uniform_start(mdp.n_states) if start is None else np.asarray(start, float)
        self.optimal_hard = self._value(mdp.solve_hard(self.true_reward, tol=tol).policy)
        self.optimal_soft = self._value(mdp.solve_soft(self.true_reward, tol=tol).policy)

    def _value(self, policy: np.ndarray) -> float:
        return self.mdp.value(policy, self.true_reward, self.start)

    def of(self, learned_reward: np.ndarray) -> EVDResult:
        """Hard and soft EVD of a learned reward against this truth."""
        learned_reward = np.asarray(learned_reward, dtype=np.float64)
        if learned_reward.shape != (self.mdp.n_states,):
            raise ValueError(f"rewards must have shape ({self.mdp.n_states},)")
        if not np.all(np.isfinite(learned_reward)):
            raise ValueError("learned reward is not finite")
        learned_hard = self._value(self.mdp.solve_hard(learned_reward, tol=self.tol).policy)
        learned_soft = self._value(self.mdp.solve_soft(learned_reward, tol=self.tol).policy)
        return EVDResult(
            hard=self.optimal_hard - learned_hard,
            soft=self.optimal_soft - learned_soft,
            optimal_value=self.optimal_hard,
            learned_value=learned_hard,
        )


def expected_value_difference(
    mdp: MDP, true_reward: np.ndarray, learned_reward: np.ndarray, tol: float = 1e-10,
    start: np.ndarray | None = None,
) -> EVDResult:
    """Hard and soft EVD of a learned reward against the true one, from `start` (uniform)."""
    return EVDReference(mdp, true_reward, tol, start).of(learned_reward)


def evd(
    mdp: MDP, true_reward: np.ndarray, learned_reward: np.ndarray,
    start: np.ndarray | None = None,
) -> float:
    """The hard-policy EVD alone (the number Table II reports)."""
    return expected_value_difference(mdp, true_reward, learned_reward, start=start).hard
