"""Expected value difference, exactly as Levine's toolkit computes it (REFERENCE.md).

EVD = value(optimal policy of the true reward) - value(optimal policy of the learned reward),
both evaluated on the true reward with the discounted occupancy from a uniform start. The soft
variant uses the MaxEnt policies of the two rewards instead of the deterministic optimal ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mdp import MDP

__all__ = ["EVDResult", "expected_value_difference", "evd"]


@dataclass(frozen=True)
class EVDResult:
    hard: float
    soft: float
    optimal_value: float
    learned_value: float


def expected_value_difference(
    mdp: MDP, true_reward: np.ndarray, learned_reward: np.ndarray, tol: float = 1e-10
) -> EVDResult:
    """Hard and soft EVD of a learned reward against the true one, from a uniform start."""
    true_reward = np.asarray(true_reward, dtype=np.float64)
    learned_reward = np.asarray(learned_reward, dtype=np.float64)
    if true_reward.shape != (mdp.n_states,) or learned_reward.shape != (mdp.n_states,):
        raise ValueError(f"rewards must have shape ({mdp.n_states},)")
    if not np.all(np.isfinite(learned_reward)):
        raise ValueError("learned reward is not finite")
    start = np.full(mdp.n_states, 1.0 / mdp.n_states)
    policies = np.stack(
        [
            mdp.solve_hard(true_reward, tol=tol).policy,
            mdp.solve_hard(learned_reward, tol=tol).policy,
            mdp.solve_soft(true_reward, tol=tol).policy,
            mdp.solve_soft(learned_reward, tol=tol).policy,
        ]
    )
    values = [mdp.value(p, true_reward, start) for p in policies]
    return EVDResult(
        hard=values[0] - values[1],
        soft=values[2] - values[3],
        optimal_value=values[0],
        learned_value=values[1],
    )


def evd(mdp: MDP, true_reward: np.ndarray, learned_reward: np.ndarray) -> float:
    """The hard-policy EVD alone (the number Table II reports)."""
    return expected_value_difference(mdp, true_reward, learned_reward).hard
