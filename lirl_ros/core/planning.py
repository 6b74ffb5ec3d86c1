"""Planning primitives the baselines share, built only on the MDP engine's own operations.

Three things the engine's value iteration does not give the baselines directly:

* ``policy_iteration``: the exact optimal Q* for a state or state-action reward, warm-started
  from a previous solution. Policy evaluation is one sparse LU (``MDP.occupancy_solver``) and
  one triangular solve; when a new reward leaves the old policy greedy (most MCMC proposals of
  BIRL and BNP-FIRL, most subgradient steps of MMP) the factorisation is reused and a solve
  costs a few hundredths of a millisecond on 32x32, instead of hundreds of backups.
* finite-horizon feature expectations of a policy that match how the demonstrations were
  counted (``DemonstrationCounts.discounted_visits`` sums gamma^t over the steps a demonstration
  has), so that apprenticeship learning and MMP compare like with like;
* the Boltzmann (BIRL) log-likelihood of (state, action) counts under alpha * Q*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import nnls

from .demos import DemonstrationCounts
from .mdp import MDP

__all__ = [
    "PolicySolution",
    "policy_iteration",
    "one_hot",
    "horizon_weights",
    "DemonstrationStatistics",
    "demonstration_statistics",
    "policy_visits",
    "boltzmann_log_likelihood",
    "simplex_least_squares",
]

#: Switch an action only when it beats the current one by this much relative to max |Q|,
#: so that policy iteration terminates on ties instead of cycling between equal actions.
_SWITCH_TOLERANCE = 1e-10


@dataclass(frozen=True)
class PolicySolution:
    """An optimal deterministic policy, its values, Q* and the LU of (I - gamma P_pi^T)."""

    actions: np.ndarray
    v: np.ndarray
    q: np.ndarray
    solver: spla.SuperLU
    iterations: int

    @property
    def policy(self) -> np.ndarray:
        """The policy as an S x A one-hot matrix."""
        return one_hot(self.actions, self.q.shape[1])


def one_hot(actions: np.ndarray, n_actions: int) -> np.ndarray:
    """S x A matrix with a one at (s, actions[s])."""
    pi = np.zeros((len(actions), n_actions))
    pi[np.arange(len(actions)), actions] = 1.0
    return pi


def policy_iteration(
    mdp: MDP,
    reward: np.ndarray,
    start: PolicySolution | None = None,
    max_iterations: int = 500,
) -> PolicySolution:
    """Exact Q* of a state (S,) or state-action (S, A) reward by Howard's policy iteration.

    Warm-started from ``start`` (a previous solution), the old factorisation is reused for the
    first evaluation, so a reward change that keeps the policy greedy costs one solve.
    """
    reward = np.asarray(reward, dtype=np.float64)
    states = np.arange(mdp.n_states)
    state_action = reward[:, None] if reward.ndim == 1 else reward
    if start is None:
        # One-step lookahead on the reward: a cheap start that is usually a few switches away.
        r_state = reward if reward.ndim == 1 else reward.max(axis=1)
        actions = np.argmax(state_action + mdp.discount * mdp.expected_next(r_state), axis=1)
        solver = None
    else:
        actions, solver = start.actions.copy(), start.solver
    for iteration in range(1, max_iterations + 1):
        if solver is None:
            solver = mdp.occupancy_solver(one_hot(actions, mdp.n_actions))
        r_pi = np.broadcast_to(state_action, (mdp.n_states, mdp.n_actions))[states, actions]
        v = solver.solve(np.ascontiguousarray(r_pi), "T")
        q = state_action + mdp.discount * mdp.expected_next(v)
        best = np.argmax(q, axis=1)
        gain = q[states, best] - q[states, actions]
        switch = gain > _SWITCH_TOLERANCE * max(1.0, float(np.abs(q).max()))
        if not switch.any() or iteration == max_iterations:
            break
        actions = np.where(switch, best, actions)
        solver = None
    return PolicySolution(actions=actions, v=q[states, actions], q=q, solver=solver,
                          iterations=iteration)


def horizon_weights(mass: float, discount: float) -> np.ndarray:
    """Per-step weights gamma^t whose sum is ``mass`` (a fractional last step takes the rest).

    ``mass`` is the demonstrations' discounted visits per demonstration, sum_t gamma^t over
    their steps; for equal-length demonstrations this reproduces their horizon exactly.
    """
    if mass <= 0:
        return np.zeros(0)
    if discount == 0.0:
        return np.array([mass])
    # Longest horizon: until the geometric tail is negligible (long demonstrations).
    cap = int(np.ceil(np.log(1e-8) / np.log(discount)))
    full = discount ** np.arange(cap)
    cumulative = np.cumsum(full)
    steps = int(np.searchsorted(cumulative, mass - 1e-12))
    if steps >= cap:
        return full
    weights = full[: steps + 1].copy()
    weights[steps] = mass - (cumulative[steps - 1] if steps > 0 else 0.0)
    return weights


@dataclass(frozen=True)
class DemonstrationStatistics:
    """What feature-matching methods need of one set of demonstrations, per demonstration."""

    visits: np.ndarray  # (S,) mean discounted state visits
    start: np.ndarray  # (S,) empirical start distribution
    weights: np.ndarray  # per-step discount weights matching the visits' mass
    state_action: np.ndarray  # (S, A) undiscounted (state, action) counts, all demonstrations
    n_demonstrations: int


def demonstration_statistics(counts: DemonstrationCounts) -> DemonstrationStatistics:
    """Pool every group of ``counts`` (callers subset by proficiency first)."""
    n = int(counts.n_demonstrations.sum())
    if n == 0:
        raise ValueError("no demonstrations")
    visits = counts.discounted_visits.sum(axis=0) / n
    start = counts.start_counts.sum(axis=0) / n
    return DemonstrationStatistics(
        visits=visits,
        start=start,
        weights=horizon_weights(float(visits.sum()), counts.discount),
        state_action=counts.state_action.sum(axis=0),
        n_demonstrations=n,
    )


def policy_visits(
    transition_t: sp.csr_matrix, policy: np.ndarray, start: np.ndarray, weights: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon discounted state and state-action visits of a (stochastic) policy.

    ``transition_t`` is ``mdp.transition.T`` in CSR; returns (S,) sum_t w_t x_t and the (S, A)
    visits sum_t w_t x_t(s) pi(a|s), one sparse mat-vec per step.
    """
    x = np.asarray(start, dtype=np.float64)
    visits = np.zeros_like(x)
    for weight in weights:
        visits += weight * x
        x = transition_t @ (policy * x[:, None]).ravel()
    return visits, policy * visits[:, None]


def boltzmann_log_likelihood(
    q: np.ndarray, state_action: np.ndarray, confidence: float, rows: np.ndarray | None = None
) -> float:
    """sum_{s,a} c(s,a) log softmax_a(confidence * Q(s, .)), over ``rows`` (visited states)."""
    if rows is not None:
        q, state_action = q[rows], state_action[rows]
    scaled = confidence * q
    peak = scaled.max(axis=1, keepdims=True)
    log_z = peak[:, 0] + np.log(np.exp(scaled - peak).sum(axis=1))
    return float(np.sum(state_action * scaled) - state_action.sum(axis=1) @ log_z)


def simplex_least_squares(points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """lambda on the simplex minimising |points @ lambda - target| (points: F x k columns).

    The sum-to-one constraint is a heavily weighted extra row of a non-negative least squares
    problem; the result is renormalised. Used for AL's mixture weights and SAL's min-norm point.
    """
    scale = max(1.0, float(np.abs(points).max(initial=0.0)), float(np.abs(target).max()))
    rho = 1e3 * scale
    design = np.vstack([points, np.full((1, points.shape[1]), rho)])
    rhs = np.append(target, rho)
    lam, _ = nnls(design, rhs, maxiter=50 * design.shape[1])
    total = lam.sum()
    return lam / total if total > 0 else np.full(points.shape[1], 1.0 / points.shape[1])
