"""Bayesian IRL (Ramachandran & Amir 2007) sampled with PolicyWalk.

Posterior over a reward r = B theta: B is the identity (``basis="states"``, default: one reward
per state, as Ramachandran & Amir and the toolkit-style benchmarks run it) or the feature
matrix (``basis="features"``: linear weights). Likelihood of the positive demonstrations'
(state, action) counts (proficiency > 0) under the Boltzmann policy of the optimal Q*:

    log P(D | r) = sum_{s,a} c(s,a) [alpha Q*(s,a; r) - log sum_b exp(alpha Q*(s,b; r))],

with confidence alpha (``confidence``, default 1). Prior: independent Gaussian N(0, sigma^2) on
theta (``prior="gaussian"``, sigma = ``prior_scale``, default 5, the size of the objectworld
rewards' nonzero levels) or Laplace (``prior="laplace"``, scale ``prior_scale``), truncated to
the PolicyWalk box |theta_k| <= ``bound`` (default 20).

PolicyWalk: each step moves one coordinate, chosen uniformly, by +-``step`` (default 2) on the
lattice, rejects moves outside the box, and accepts by Metropolis-Hastings. Its speed trick is
that Q* is re-solved incrementally: the current policy is re-evaluated under the proposed reward
with its cached LU factorisation (one triangular solve), and policy iteration runs only if the
proposal makes another action greedy somewhere, and then evaluates the nearby policies by a
low-rank correction of a cached factorisation (``planning.policy_iteration``), far cheaper
than a cold solve (docs/algorithms.md, 'BIRL').

The chain runs ``n_samples`` steps (default 12 000) after ``burn_in`` (default 3 000), all
drawn from ``numpy.random.default_rng(seed)``: the same seed gives the same chain (short of
mixed with one reward per state, see docs/algorithms.md, 'BIRL'). It starts
at theta = 0, or at ``init``'s reward (states basis) / weights (features basis). The reported
reward is the posterior mean of r over the kept steps; ``variance`` holds its per-state
posterior variance.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lirl_ros.core.algorithms.results import (
    FitResult,
    IRLProblem,
    LinearRewardModel,
    irl_algorithm,
    warm_linear_weights,
)
from lirl_ros.core.config import Settings, setting
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.engine.planning import (
    PolicySolution,
    _Factor,
    boltzmann_log_likelihood,
    policy_iteration,
)

__all__ = ["BIRLOptions", "BoltzmannLikelihood", "fit"]


class BoltzmannLikelihood:
    """Incremental log P(D | r) under alpha * Q*: each call warm-starts from the last solution."""

    def __init__(self, mdp: MDP, state_action: np.ndarray, confidence: float) -> None:
        if confidence <= 0:
            raise ValueError(f"confidence must be positive, got {confidence}")
        self.mdp = mdp
        self.rows = np.flatnonzero(state_action.sum(axis=1) > 0)
        self.counts = np.ascontiguousarray(state_action[self.rows])
        self.confidence = float(confidence)
        self._recent: _Factor | None = None  # the last factorisation, shared by proposals

    def __call__(
        self, reward: np.ndarray, start: PolicySolution | None
    ) -> tuple[float, PolicySolution]:
        solution = policy_iteration(self.mdp, reward, start, factor_hint=self._recent)
        self._recent = solution.factor
        q = solution.q[self.rows]
        return boltzmann_log_likelihood(q, self.counts, self.confidence), solution


def _log_prior(theta: np.ndarray | float, prior: str, scale: float) -> np.ndarray | float:
    if prior == "gaussian":
        return -0.5 * (np.asarray(theta) / scale) ** 2
    return -np.abs(theta) / scale


@dataclass(frozen=True)
class BIRLOptions(Settings):
    """BIRL's options (docs/algorithms.md, 'BIRL')."""

    OWNER: ClassVar[str] = "birl option"

    basis: str = setting(
        "states", "the reward sampled: states: one value per state; features: linear weights",
        choices=("states", "features"))
    confidence: float = setting(
        1.0, "alpha of the likelihood's Boltzmann policy exp(alpha Q*)", low=0.0, high=1e6,
        open_low=True)
    prior: str = setting(
        "gaussian", "independent prior on each reward parameter, truncated to +-bound",
        choices=("gaussian", "laplace"))
    prior_scale: float = setting(
        5.0, "the prior's scale: sigma of the Gaussian, b of the Laplace", low=0.0, high=1e6,
        open_low=True)
    bound: float = setting(
        20.0, "PolicyWalk's box: each reward parameter stays within +-bound", low=0.0, high=1e6,
        open_low=True)
    step: float = setting(
        2.0, "PolicyWalk's lattice step: a proposal moves one coordinate by +-step", low=0.0,
        high=1e6, open_low=True)
    n_samples: int = setting(
        12_000, "chain steps kept after burn_in (the reward is their posterior mean)", low=1,
        high=1_000_000)
    burn_in: int = setting(3_000, "chain steps discarded first", low=0, high=1_000_000)


@irl_algorithm("birl", settings=BIRLOptions)
def fit(problem: IRLProblem, options: BIRLOptions) -> FitResult:
    """PolicyWalk BIRL on the positive demonstrations; the posterior mean reward."""
    basis, confidence, prior = options.basis, options.confidence, options.prior
    prior_scale, bound, step = options.prior_scale, options.bound, options.step
    n_samples, burn_in = options.n_samples, options.burn_in
    positive = problem.positive("BIRL")
    mdp, features, init = problem.mdp, problem.features, problem.init
    by_state = basis == "states"
    n_params = mdp.n_states if by_state else features.shape[1]
    likelihood = BoltzmannLikelihood(mdp, positive.state_action.sum(axis=0), confidence)

    theta = np.zeros(n_params)
    if init is not None:
        if by_state and np.shape(init.reward) == (mdp.n_states,):
            theta = np.array(init.reward, dtype=np.float64)
        elif not by_state and (warm := warm_linear_weights(init, n_params)) is not None:
            theta = warm
    theta = np.clip(np.round(theta / step) * step, -bound, bound)
    reward = theta.copy() if by_state else features @ theta
    log_lik, solution = likelihood(reward, None)

    total = burn_in + n_samples
    rng = np.random.default_rng(problem.seed)
    coordinates = rng.integers(0, n_params, size=total)
    moves = np.where(rng.random(total) < 0.5, -step, step)
    log_uniforms = np.log(rng.random(total))
    reward_sum = np.zeros(mdp.n_states)
    reward_sq = np.zeros(mdp.n_states)
    theta_sum = np.zeros(n_params)
    accepted = 0
    for i in range(total):
        k, move = coordinates[i], moves[i]
        proposed = theta[k] + move
        if abs(proposed) <= bound + 1e-12:
            if by_state:
                candidate = reward.copy()
                candidate[k] += move
            else:
                candidate = reward + move * features[:, k]
            cand_lik, cand_solution = likelihood(candidate, solution)
            delta = (
                cand_lik
                - log_lik
                + float(
                    _log_prior(proposed, prior, prior_scale)
                    - _log_prior(theta[k], prior, prior_scale)
                )
            )
            if log_uniforms[i] < delta:
                theta[k], reward, log_lik, solution = proposed, candidate, cand_lik, cand_solution
                accepted += 1
        if i >= burn_in:
            reward_sum += reward
            reward_sq += reward * reward
            theta_sum += theta
    mean = reward_sum / n_samples
    variance = np.maximum(reward_sq / n_samples - mean * mean, 0.0)
    model = None
    if not by_state:  # the posterior mean of a linear reward is the mean weights' reward
        model = LinearRewardModel(theta_sum / n_samples, 0.0)
    return problem.result(
        mean,
        iterations=total,
        objective=log_lik,
        converged=True,
        model=model,
        variance=variance,
        info={
            "demonstrations_used": positive.total,
            "acceptance_rate": accepted / total,
            "basis": basis,
            "seed": problem.seed,
        },
    )
