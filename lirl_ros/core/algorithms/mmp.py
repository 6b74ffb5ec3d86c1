"""Maximum margin planning (Ratliff, Bagnell & Zinkevich 2006) and its supervised variant SMMP.

``fit`` minimises, over linear rewards r = Phi w of the positive demonstrations (proficiency > 0)
pooled into one example (the counts are aggregated, so one loss-augmented plan per fit step),

    f(w) = lambda/2 |w|^2 + max_pi [ w . mu(pi) + l . nu(pi) ] - w . mu_E,

by the subgradient method: g = lambda w + mu(pi*) - mu_E, where pi* is the optimal policy of
the loss-augmented reward w . phi(s) + l(s, a) (exact policy iteration, warm-started from the
previous step's policy). mu and nu are a policy's discounted state-feature and state-action
visits over the demonstrations' horizon from their empirical start states (``horizon=
"matched"``; ``"toolkit"`` uses the toolkit's infinite-horizon, uniform-start occupancy, see
``al``).

Choices the paper leaves open:

* loss ``loss="action"`` (default, the toolkit's): l(s, a) = 1 - c(s, a) / c(s) at states the
  experts visited (the fraction of expert visits to s that took another action), 0 elsewhere;
  ``loss="state"``: l(s, a) = 1 at states no expert visited (a state-visitation Hamming
  loss), 0 at visited ones (the two compared: docs/algorithms.md, 'MMP').
* L2 weight ``l2`` = lambda, default 0.1; step size eta_t = ``step_size`` / sqrt(t), default 1
  (a standard diminishing rule for a non-smooth objective), ``max_iterations`` 200.
* the returned w is the iterate with the lowest objective (f is evaluated exactly at every
  iterate from the same loss-augmented plan the subgradient uses); w_0 = 0 or ``init``.

``fit_supervised`` is SMMP (the LIRL paper's supervised MMP): the same objective plus a hinge
penalty that asks the learned value of every negative group g's feature expectations to lie
below the positives' by a margin,

    + C * sum_g (n_g / n_neg) * max(0, m_g + w . mu_g - w . mu_E),

with m_g = ``negative_margin`` (default 1) times the negatives' discounted steps per
demonstration: a negative demonstration counts as wrong at every step, the largest Hamming loss
MMP's margin can take. C = ``negative_weight`` (default 1). Its subgradient C (mu_g - mu_E) is
added while the hinge is active.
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
from lirl_ros.core.config import Settings, group, setting
from lirl_ros.core.engine.planning import (
    HORIZON_MEANING,
    HORIZONS,
    PolicySolution,
    demonstration_statistics,
    policy_iteration,
    policy_visits,
)

__all__ = ["MMPOptions", "SMMPOptions", "fit", "fit_supervised", "loss_matrix"]


def loss_matrix(state_action: np.ndarray, kind: str = "action") -> np.ndarray:
    """The (S, A) loss l(s, a) of a policy against the demonstrations' (state, action) counts."""
    visits = state_action.sum(axis=1)
    visited = visits > 0
    if kind == "action":
        loss = np.zeros_like(state_action)
        loss[visited] = 1.0 - state_action[visited] / visits[visited, None]
        return loss
    if kind == "state":
        return np.repeat((~visited)[:, None].astype(np.float64), state_action.shape[1], axis=1)
    raise ValueError(f"loss must be 'action' or 'state', got {kind!r}")


@dataclass(frozen=True)
class MMPOptions(Settings):
    """MMP's options (SMMP takes them all)."""

    OWNER: ClassVar[str] = "mmp option"

    l2: float = setting(
        0.1, "lambda: the weight of the L2 term lambda/2 w.w of the objective", low=0.0,
        high=1e6)
    step_size: float = setting(
        1.0, "subgradient step at iteration t is step_size / sqrt(t)", low=0.0, high=1e6,
        open_low=True)
    max_iterations: int = setting(
        200, "subgradient steps (the iterate with the lowest objective is returned)", low=1,
        high=100_000)
    loss: str = setting(
        "action", "the loss l(s, a): action: the fraction of expert visits to s that took "
        "another action (the toolkit's); state: 1 at states no expert visited",
        choices=("action", "state"))
    horizon: str = setting("matched", HORIZON_MEANING, choices=HORIZONS)


@dataclass(frozen=True)
class SMMPOptions(Settings):
    """SMMP's options: the negatives' hinge, and MMP's."""

    OWNER: ClassVar[str] = "smmp option"

    negative_weight: float = setting(
        1.0, "C: the weight of the hinge keeping the negatives' value below the positives'",
        low=0.0, high=1e6)
    negative_margin: float = setting(
        1.0, "the hinge's margin, in the negatives' discounted steps per demonstration",
        low=0.0, high=1e6)
    mmp: MMPOptions = group(MMPOptions)


def _subgradient(
    problem: IRLProblem,
    negatives: list[tuple[float, np.ndarray, float]],
    options: MMPOptions,
) -> FitResult:
    """MMP's subgradient loop (SMMP's too); negatives are (weight, mu_g, margin_g) hinge terms."""
    l2, step_size, max_iterations = options.l2, options.step_size, options.max_iterations
    loss = options.loss
    positive = problem.positive("MMP")
    features = problem.features
    stats = demonstration_statistics(positive, options.horizon)
    mu_e = features.T @ stats.visits
    losses = loss_matrix(stats.state_action, loss)
    transition_t = problem.mdp.transition_t
    w = warm_linear_weights(problem.init, problem.n_features)
    w = np.zeros(problem.n_features) if w is None else w
    best_w, best_f = w.copy(), np.inf
    plan: PolicySolution | None = None
    history = []
    for iteration in range(1, max_iterations + 1):
        reward = features @ w
        plan = policy_iteration(problem.mdp, reward[:, None] + losses, plan)
        visits, sa_visits = policy_visits(transition_t, plan.policy, stats.start, stats.weights)
        mu = features.T @ visits
        objective = (
            0.5 * l2 * float(w @ w) + float(w @ (mu - mu_e)) + float(np.sum(losses * sa_visits))
        )
        gradient = l2 * w + mu - mu_e
        for weight, mu_g, margin in negatives:
            hinge = margin + float(w @ (mu_g - mu_e))
            if hinge > 0:
                objective += weight * hinge
                gradient = gradient + weight * (mu_g - mu_e)
        history.append(objective)
        if objective < best_f:
            best_w, best_f = w.copy(), objective
        w = w - (step_size / np.sqrt(iteration)) * gradient
    return problem.linear_result(
        LinearRewardModel(best_w, 0.0),
        iterations=max_iterations,
        objective=best_f,
        converged=True,
        info={
            "demonstrations_used": positive.total,
            "loss": loss,
            "objective_history": np.array(history),
        },
    )


@irl_algorithm("mmp", settings=MMPOptions)
def fit(problem: IRLProblem, options: MMPOptions) -> FitResult:
    """MMP on the positive demonstrations (deterministic: ``seed`` is unused)."""
    return _subgradient(problem, [], options)


@irl_algorithm("smmp", settings=SMMPOptions)
def fit_supervised(problem: IRLProblem, options: SMMPOptions) -> FitResult:
    """SMMP: MMP (its options) plus a hinge keeping the negatives' learned value below the
    positives'."""
    negative = problem.negative()
    n_neg = max(negative.total, 1)
    mass = negative.discounted_visits.sum(axis=1) / np.maximum(negative.n_demonstrations, 1)
    negatives = [
        (options.negative_weight * n / n_neg, mu_g, options.negative_margin * float(m))
        for n, mu_g, m in zip(
            negative.n_demonstrations, negative.feature_expectations(problem.features), mass
        )
    ]
    result = _subgradient(problem, negatives, options.mmp)
    result.info["negative_demonstrations_used"] = negative.total
    return result
