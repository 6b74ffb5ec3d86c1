"""The MaxEnt (soft-Bellman) demonstration log-likelihood and its gradient in the reward.

log P(D | r) = sum_{s,a} c(s,a) [Q(s,a) - V(s)]. Its gradient is the empirical state counts minus
the discounted visitation of the soft policy started from the demonstrations' pseudo initial
distribution (state counts minus gamma times expected successor counts), one exact sparse solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .mdp import MDP, SoftSolution, WarmSoftSolver

__all__ = ["SoftLikelihood", "soft_log_likelihood"]


@dataclass(frozen=True)
class SoftLikelihood:
    value: float
    gradient: np.ndarray
    solution: SoftSolution


def soft_log_likelihood(
    mdp: MDP,
    reward: np.ndarray,
    state_action_counts: np.ndarray,
    tol: float = 1e-8,
    v_init: np.ndarray | None = None,
    solver: WarmSoftSolver | None = None,
) -> SoftLikelihood:
    """Log-likelihood of (state, action) counts under the soft policy of `reward`, and d/dr.

    A WarmSoftSolver (one per proficiency group in an optimiser) makes repeated calls cheap.
    """
    if solver is not None:
        solution = solver.solve(reward)
    else:
        solution = mdp.solve_soft(reward, tol=tol, v_init=v_init)
    log_policy = solution.q - solution.v[:, None]
    value = float(np.sum(state_action_counts * log_policy))
    state_counts = state_action_counts.sum(axis=1)
    successor_counts = mdp.transition.T @ state_action_counts.ravel()
    pseudo_start = state_counts - mdp.discount * successor_counts
    if solver is not None:
        visitation = solver.occupancy(solution.policy, pseudo_start)
    else:
        visitation = mdp.occupancy(solution.policy, pseudo_start)
    return SoftLikelihood(value, state_counts - visitation, solution)
