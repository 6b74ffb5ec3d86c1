"""A fitted model with every step cost scaled: a coarse start's model made ready for finer cells.

A model learned on learning cells k map cells wide prices a step across one of them; on the
map's own cells a route takes about k times as many steps. How much of that the fine fit wants
depends on the model: MaxEnt, without a prior on its scale, priced a 5 cm step at 1/7.6 of its
25 cm step, and its unscaled start left float range before the first step; LIRL, whose GP
prior holds its scale, at 1/1.2 (docs/maps.md, "Coarse starts"). So the start takes the scale
among 1, k^-1/2 and k^-1 under which the expert drives on the fine cells are likeliest
(`start_scale`; the likelihood estimated from at most SCALE_GOALS goals' routes). The reward
whose step cost softplus(-r) (core.engine.goals) is alpha times r's is
-softplus^-1(alpha softplus(-r)).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from lirl_ros.core.algorithms.lirl.model import LIRLModel
from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for
from lirl_ros.core.engine.mdp import MDP

__all__ = ["SCALE_GOALS", "scaled_reward", "start_scale", "with_scaled_steps"]

#: Distinct goals whose routes score each candidate scale: an estimate of the likelihood (its
#: steps' term exact, its path sums' from these goals' routes), so that choosing costs three
#: LUs and a few solves, not three full evaluations (docs/maps.md, "Coarse starts").
SCALE_GOALS = 64


def start_scale(reward: np.ndarray, mdp: MDP, counts: DemonstrationCounts,
                demonstrator: DemonstratorOptions, factor: float) -> float:
    """The step cost scale, among 1, factor^-1/2 and factor^-1, under which the expert
    (positive) drives are likeliest with `reward` (a coarse model's on the fine cells); 1
    where there are none or no scale gives a finite likelihood."""
    experts = counts.subset(lambda level: level > 0)
    if experts.total == 0:
        return 1.0
    likelihood = goal_likelihood_for(mdp, experts, demonstrator, merge=True)
    if likelihood is None:
        return 1.0
    best, chosen = -np.inf, 1.0
    for alpha in (1.0, factor ** -0.5, 1.0 / factor):
        try:
            value = likelihood.value(0, scaled_reward(reward, alpha), sample=SCALE_GOALS)
        except FloatingPointError:  # path sums out of range at this scale
            continue
        if value > best:
            best, chosen = value, alpha
    return chosen


def scaled_reward(reward: np.ndarray, alpha: float) -> np.ndarray:
    """The reward whose step cost softplus(-r') is alpha times softplus(-r) (alpha > 0)."""
    if not alpha > 0:
        raise ValueError(f"a step cost scale must be positive, got {alpha}")
    cost = alpha * np.logaddexp(0.0, -np.asarray(reward, dtype=np.float64))
    # softplus^-1(y) = log(expm1(y)) = y + log(-expm1(-y)): the second form for large y.
    with np.errstate(divide="ignore"):
        inverse = cost + np.log(-np.expm1(-cost))
    return -np.maximum(inverse, -745.0)  # a zero cost (r = +inf) stays finite


def with_scaled_steps(result: FitResult, alpha: float, features: np.ndarray) -> FitResult | None:
    """`result` with its model's step costs times alpha, as a warm start (a GP's inducing
    outputs mapped, a linear model refitted by least squares on the distinct rows of
    `features`); None for a result without such a model."""
    model = result.model
    if isinstance(model, LIRLModel):
        scaled = dataclasses.replace(model, u=scaled_reward(model.u, alpha), soft_values=None)
    elif isinstance(model, LinearRewardModel):
        rows = np.unique(np.asarray(features, dtype=np.float64), axis=0)
        design = np.column_stack([rows, np.ones(len(rows))])
        target = scaled_reward(model.predict(rows), alpha)
        solution = np.linalg.lstsq(design, target, rcond=None)[0]
        scaled = LinearRewardModel(solution[:-1], float(solution[-1]))
    else:
        return None
    return dataclasses.replace(result, model=scaled, reward=scaled_reward(result.reward, alpha),
                               info=dict(result.info))
