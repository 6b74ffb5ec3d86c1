"""Planning primitives the baselines share, built only on the MDP engine's own operations.

Three things the engine's value iteration does not give the baselines directly:

* ``policy_iteration``: the exact optimal Q* for a state or state-action reward, warm-started
  from a previous solution. Policy evaluation is one LU (``MDP.occupancy_solver``) and
  one triangular solve; when a new reward leaves the old policy greedy (most MCMC proposals of
  BIRL and BNP-FIRL, most subgradient steps of MMP) the factorisation is reused and a solve
  is one triangular solve instead of hundreds of backups (timings: docs/algorithms.md).
* finite-horizon feature expectations of a policy that match how the demonstrations were
  counted (``DemonstrationCounts.discounted_visits`` sums gamma^t over the steps a demonstration
  has), so that apprenticeship learning and MMP compare like with like;
* the Boltzmann (BIRL) log-likelihood of (state, action) counts under alpha * Q*.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import nnls

from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.mdp import MDP, logsumexp_rows, one_hot

__all__ = [
    "PolicySolution",
    "policy_iteration",
    "one_hot",
    "horizon_weights",
    "DemonstrationStatistics",
    "demonstration_statistics",
    "HORIZONS",
    "HORIZON_MEANING",
    "policy_visits",
    "boltzmann_log_likelihood",
    "simplex_least_squares",
]

#: Switch an action only when it beats the current one by this much relative to max |Q|,
#: so that policy iteration terminates on ties instead of cycling between equal actions.
_SWITCH_TOLERANCE = 1e-10


class _Factor:
    """LU of I - gamma P^T for a base policy, evaluating nearby policies by Woodbury.

    A policy that differs from the base at the states C has I - gamma P = (I - gamma P_base)
    - E_C D with D = gamma (P - P_base)[C], so its values are y + Z (I - D Z)^-1 D y with
    y = A_base^-1 r and Z = A_base^-1 E_C: |C| cached columns and a |C| x |C| solve, exact,
    instead of a new factorisation. Columns are solved once per base and kept.
    """

    def __init__(self, mdp: MDP, actions: np.ndarray, capacity: int) -> None:
        self.mdp = mdp
        self.actions = actions.copy()
        self.solver = mdp.occupancy_solver(one_hot(actions, mdp.n_actions))
        self._slot = np.full(mdp.n_states, -1, dtype=np.int64)
        self._columns = np.empty((mdp.n_states, capacity))
        self._used = 0

    def room_for(self, changed: np.ndarray) -> bool:
        return self._used + int(np.count_nonzero(self._slot[changed] < 0)) <= self._columns.shape[1]

    def _columns_of(self, states: np.ndarray) -> np.ndarray:
        missing = states[self._slot[states] < 0]
        if missing.size:
            unit = np.zeros((self.mdp.n_states, missing.size))
            unit[missing, np.arange(missing.size)] = 1.0
            block = slice(self._used, self._used + missing.size)
            self._columns[:, block] = self.solver.solve(unit, "T")
            self._slot[missing] = np.arange(block.start, block.stop)
            self._used = block.stop
        return self._columns[:, self._slot[states]]

    def values(self, actions: np.ndarray, r_pi: np.ndarray) -> np.ndarray:
        """V of the deterministic policy ``actions`` for per-state rewards r_pi."""
        y = self.solver.solve(r_pi, "T")
        changed = np.flatnonzero(actions != self.actions)
        if changed.size == 0:
            return y
        mdp = self.mdp
        z = self._columns_of(changed)
        new_s, new_p = (
            mdp.successors[changed, actions[changed]],
            mdp.probabilities[changed, actions[changed]],
        )
        old_a = self.actions[changed]
        old_s, old_p = mdp.successors[changed, old_a], mdp.probabilities[changed, old_a]

        def apply_d(x: np.ndarray) -> np.ndarray:
            new = np.einsum("nk,nk...->n...", new_p, x[new_s])
            return mdp.discount * (new - np.einsum("nk,nk...->n...", old_p, x[old_s]))

        small = np.eye(changed.size) - apply_d(z)
        return y + z @ np.linalg.solve(small, apply_d(y))


@dataclass(frozen=True)
class PolicySolution:
    """An optimal deterministic policy, its values and Q*, and the factor to warm-start from."""

    actions: np.ndarray
    v: np.ndarray
    q: np.ndarray
    iterations: int
    factor: _Factor

    @property
    def policy(self) -> np.ndarray:
        """The policy as an S x A one-hot matrix."""
        return one_hot(self.actions, self.q.shape[1])


def policy_iteration(
    mdp: MDP,
    reward: np.ndarray,
    start: PolicySolution | None = None,
    max_iterations: int = 500,
    max_changes: int = 32,
    tolerance: float = _SWITCH_TOLERANCE,
    factor_hint: _Factor | None = None,
) -> PolicySolution:
    """Exact Q* of a state (S,) or state-action (S, A) reward by Howard's policy iteration.

    Warm-started from ``start`` (a previous solution), it reuses that solution's factorisation:
    policies within ``max_changes`` changed states of the factored one are evaluated by a
    low-rank (Woodbury) correction, so a reward change that moves the policy a little costs a
    triangular solve and a small dense solve, not a new LU. ``factor_hint`` (e.g. the
    factor of a rejected MCMC proposal) is tried before ``start``'s own: any factored policy
    close enough to the evaluated one will do.
    """
    reward = np.asarray(reward, dtype=np.float64)
    states = np.arange(mdp.n_states)
    state_action = reward[:, None] if reward.ndim == 1 else reward
    if start is None:
        # One-step lookahead on the reward: a cheap start that is usually a few switches away.
        r_state = reward if reward.ndim == 1 else reward.max(axis=1)
        actions = np.argmax(state_action + mdp.discount * mdp.expected_next(r_state), axis=1)
        factor = None
    else:
        actions, factor = start.actions.copy(), start.factor
    for iteration in range(1, max_iterations + 1):
        candidates = (factor_hint, factor) if iteration == 1 else (factor,)
        factor = next(
            (
                f
                for f in candidates
                if f is not None and f.room_for(np.flatnonzero(actions != f.actions))
            ),
            None,
        )
        if factor is None:
            factor = _Factor(mdp, actions, max_changes)
        r_pi = reward if reward.ndim == 1 else reward[states, actions]
        v = factor.values(actions, r_pi)
        q = state_action + mdp.discount * mdp.expected_next(v)
        best = np.argmax(q, axis=1)
        q_best, q_current = q[states, best], q[states, actions]
        scale = max(1.0, float(np.abs(q_best).max()))
        switch = q_best - q_current > tolerance * scale
        if not switch.any() or iteration == max_iterations:
            break
        actions = np.where(switch, best, actions)
    return PolicySolution(actions=actions, v=q_current, q=q, iterations=iteration, factor=factor)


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


HORIZONS = ("matched", "toolkit")
#: What each horizon means, for the algorithm options that choose one (AL, SAL, MMP, SMMP).
HORIZON_MEANING = ("feature expectations: matched: over the demonstrations' horizon from their "
                   "start states; toolkit: infinite-horizon occupancy from a uniform start (the "
                   "toolkit's)")


def demonstration_statistics(
    counts: DemonstrationCounts, horizon: str = "matched"
) -> DemonstrationStatistics:
    """Pool every group of ``counts`` (callers subset by proficiency first).

    ``horizon="matched"``: policies are compared over the demonstrations' own horizon from
    their empirical start states. ``"toolkit"`` reproduces Levine's toolkit, which compares the
    demonstrations' finite discounted counts with a policy's infinite-horizon occupancy from a
    uniform start (a mismatch in total mass that the LIRL paper's AL and MMP numbers carry).
    """
    if horizon not in HORIZONS:
        raise ValueError(f"horizon must be one of {HORIZONS}, got {horizon!r}")
    n = counts.total
    if n == 0:
        raise ValueError("no demonstrations")
    visits = counts.discounted_visits.sum(axis=0) / n
    start = counts.start_counts.sum(axis=0) / n
    mass = float(visits.sum())
    if horizon == "toolkit":
        start = np.full(counts.n_states, 1.0 / counts.n_states)
        mass = np.inf
    return DemonstrationStatistics(
        visits=visits,
        start=start,
        weights=horizon_weights(mass, counts.discount),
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
    return float(np.sum(state_action * scaled) - state_action.sum(axis=1) @ logsumexp_rows(scaled))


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
