"""MaxEnt IRL (Ziebart et al. 2008): a linear reward w . phi(s) + b fitted by L-BFGS.

Maximises the soft-Bellman log-likelihood of the positive demonstrations (proficiency > 0), the
analytic gradient being features^T (empirical counts - expected visitation). A small L2 penalty
(``l2``, default 0) is available; the toolkit's MaxEnt uses none.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from lirl_ros.core.algorithms.results import (
    REFUSED_VALUE,
    FitResult,
    IRLProblem,
    LinearRewardModel,
    irl_algorithm,
    minimize_past_refusals,
    warm_linear_weights,
)
from lirl_ros.core.config import Settings, group, setting
from lirl_ros.core.engine.goals import (
    DemonstratorOptions,
    GoalLikelihood,
    demonstrator_info,
    goal_likelihood_for,
    uses_goal_model,
)
from lirl_ros.core.engine.likelihood import pseudo_start, soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP, WarmSoftSolver
from lirl_ros.core.engine.split import SplitTerms, split_for

__all__ = ["MaxEntOptions", "fit", "objective"]


def _design(features: np.ndarray) -> np.ndarray:
    return np.column_stack([features, np.ones(len(features))])


def objective(
    params: np.ndarray,
    mdp: MDP,
    design: np.ndarray,
    state_action: np.ndarray,
    l2: float = 0.0,
    solver: WarmSoftSolver | None = None,
    start: np.ndarray | None = None,
    goals: GoalLikelihood | None = None,
    split: SplitTerms | None = None,
) -> tuple[float, np.ndarray]:
    """Negative log-likelihood (plus l2 |w|^2 / 2) of the counts and its gradient in (w, b).

    start: pseudo_start(mdp, state_action), computed once by the caller (it needs only counts).
    goals: the goal-conditioned likelihood of the same demonstrations, used instead.
    split: the same likelihood block by block (core.engine.split; `solver` holds its soft
    values and tolerance), used instead of both.
    """
    reward = design @ params
    if split is not None:
        try:
            value, gradients = split(reward[:, None], None, [solver or WarmSoftSolver(mdp)])
        except FloatingPointError:  # as the goal model's: refused, not taken
            return REFUSED_VALUE, np.zeros_like(params)
        reward_gradient = gradients[:, 0]
    elif goals is not None:
        try:
            value, reward_gradient = goals(0, reward)
        except FloatingPointError:  # a step too far for the path sums: refused, not taken
            return REFUSED_VALUE, np.zeros_like(params)
    else:
        lik = soft_log_likelihood(mdp, reward, state_action, solver=solver, start=start)
        value, reward_gradient = lik.value, lik.gradient
    penalty = 0.5 * l2 * float(params[:-1] @ params[:-1])
    grad = -(design.T @ reward_gradient)
    grad[:-1] += l2 * params[:-1]
    return -value + penalty, grad


@dataclass(frozen=True)
class MaxEntOptions(Settings):
    """MaxEnt's options (docs/algorithms.md, 'MaxEnt')."""

    OWNER: ClassVar[str] = "maxent option"

    l2: float = setting(
        0.0, "weight of the L2 penalty l2/2 w.w on the weights, not the bias (0: none, as the "
        "toolkit)", low=0.0, high=1e6)
    max_iterations: int = setting(200, "L-BFGS-B iterations at most", low=1, high=100_000)
    tol: float = setting(
        1e-8, "tolerance of the warm-started soft-Bellman and occupancy solves", low=0.0,
        high=1.0, open_low=True)
    demonstrator: DemonstratorOptions = group(DemonstratorOptions)


@irl_algorithm("maxent", settings=MaxEntOptions)
def fit(problem: IRLProblem, options: MaxEntOptions) -> FitResult:
    """MaxEnt over the positive demonstrations; init warm-starts from a previous linear fit."""
    positive = problem.positive("MaxEnt")
    state_action = positive.state_action.sum(axis=0)
    design = _design(problem.features)
    mdp = problem.mdp
    start = pseudo_start(mdp, state_action)
    split, goals = split_for(mdp), None
    if split is None:
        goals = goal_likelihood_for(mdp, positive, options.demonstrator, merge=True)
    else:  # block by block, the positive groups merged as goal_likelihood_for merges them
        goal = uses_goal_model(positive, options.demonstrator)
        split = split.terms(state_action[None], [np.concatenate(positive.routes)] if goal
                            else None, options.demonstrator.goal_discount)
    x0 = np.zeros(design.shape[1])
    warm = warm_linear_weights(problem.init, problem.n_features)
    if warm is not None:
        x0 = np.append(warm, problem.init.model.bias)
    result = minimize_past_refusals(
        objective,
        x0,
        args=(mdp, design, state_action, options.l2, WarmSoftSolver(mdp, options.tol), start,
              goals, split),
        method="L-BFGS-B",
        options={"maxiter": options.max_iterations},
    )
    if not result.fun < REFUSED_VALUE:  # a refused start stops L-BFGS at once: say so
        raise FloatingPointError("maxent: the objective is not finite where the fit starts (the "
                                 "likelihood's path sums leave float range); nothing was learned")
    return problem.linear_result(
        LinearRewardModel(result.x[:-1].copy(), float(result.x[-1])),
        iterations=int(result.nit),
        objective=float(-result.fun),
        converged=bool(result.success),
        info={"demonstrations_used": positive.total,
              **demonstrator_info(split if split is not None and split.goal else goals)},
    )
