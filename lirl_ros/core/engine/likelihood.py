"""The MaxEnt (soft-Bellman) demonstration log-likelihood and its gradient in the reward.

log P(D | r) = sum_{s,a} c(s,a) [Q(s,a) - V(s)]. Its gradient is the empirical state counts minus
the discounted visitation of the soft policy started from the demonstrations' pseudo initial
distribution (state counts minus gamma times expected successor counts), one exact sparse solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lirl_ros.core.engine.mdp import MDP, SoftSolution, WarmSoftSolver

__all__ = ["SoftLikelihood", "pseudo_start", "soft_log_likelihood"]


@dataclass(frozen=True)
class SoftLikelihood:
    value: float
    gradient: np.ndarray
    solution: SoftSolution


def pseudo_start(mdp: MDP, state_action_counts: np.ndarray) -> np.ndarray:
    """Demonstration state counts minus gamma times expected successor counts."""
    counts = np.asarray(state_action_counts, dtype=np.float64)
    return counts.sum(axis=1) - mdp.discount * (mdp.transition_t @ counts.ravel())


def soft_log_likelihood(
    mdp: MDP,
    reward: np.ndarray,
    state_action_counts: np.ndarray,
    tol: float = 1e-8,
    solver: WarmSoftSolver | None = None,
    start: np.ndarray | None = None,
    solution: SoftSolution | None = None,
) -> SoftLikelihood:
    """Log-likelihood of (state, action) counts under the soft policy of `reward`, and d/dr.

    A WarmSoftSolver (one per proficiency group in an optimiser) makes repeated calls cheap.
    start is pseudo_start(mdp, counts) when the caller has it already (it depends only on the
    counts). solution is this reward's soft solution when one was solved already (another
    group with the same reward): then only the occupancy is solved.
    """
    if solution is None:
        solution = solver.solve(reward) if solver is not None else mdp.solve_soft(reward, tol=tol)
    log_policy = solution.q - solution.v[:, None]
    value = float(np.sum(state_action_counts * log_policy))
    if start is None:
        start = pseudo_start(mdp, state_action_counts)
    if solver is not None:
        visitation = solver.occupancy(solution.policy, start)
    else:
        visitation = mdp.occupancy(solution.policy, start)
    return SoftLikelihood(value, state_action_counts.sum(axis=1) - visitation, solution)
