"""Apprenticeship learning (Abbeel & Ng 2004) and its supervised variant SAL.

``fit`` is the projection method of Abbeel & Ng over the feature expectations of the positive
demonstrations (proficiency > 0). Feature expectations mu(pi) are discounted feature counts
over the same horizon and from the same empirical start states as the demonstrations
(``horizon="matched"``, default). ``horizon="toolkit"`` reproduces Levine's toolkit instead,
which compares the demonstrations' 8-step counts with a policy's infinite-horizon occupancy
from a uniform start (what that mismatch does: docs/algorithms.md, 'Measured').
Each iteration plans the optimal deterministic policy of w . phi exactly (policy iteration,
warm-started), computes its mu, and projects: mu_bar <- mu_bar + proj(mu - mu_bar) toward mu_E,
w = mu_E - mu_bar, t = |w|. It stops when t < epsilon, |t - t_prev| < tol (the toolkit's test)
or after ``max_iterations``.

Abbeel & Ng return a mixture of the generated policies, not one reward. Which w we report is
the option ``select``: ``"max_weight"`` (default, as Levine's toolkit does: the w whose policy
gets the largest weight in the mixture min |sum_i lambda_i mu_i - mu_E| over the simplex),
``"last"`` (the last projection's w) or ``"closest"`` (the w whose own mu is nearest mu_E).
The initial policy is optimal for w_0 ~ U(0, 1)^F drawn from ``seed``, as in the toolkit.

``fit_supervised`` is SAL, the LIRL paper's fully labelled reading of SSAL (Valko et al. 2012):
the max-margin form of apprenticeship learning,

    max_{|w|_2 <= 1} t   s.t.   w . (mu_E - mu_i) >= t      for every generated policy i,
                                w . (mu_E - mu_g) >= kappa t  for every negative group g,

where mu_g are the negative demonstrations' empirical feature expectations: the reward must
rank the positives above the negatives by a margin as well as above every policy generated so
far. The solution is the min-norm point of conv{mu_E - mu_i, (mu_E - mu_g) / kappa} (a
simplex least-squares problem); each iteration adds the optimal policy of the current w and
stops when that policy violates no constraint (margin within ``tol``) or t stops changing. With
no negative demonstrations SAL is max-margin AL. The reported w is chosen by ``select``, as for AL.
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
    simplex_least_squares,
)

__all__ = ["ALOptions", "ApprenticeshipOptions", "SALOptions", "fit", "fit_supervised"]


@dataclass(frozen=True)
class ApprenticeshipOptions(Settings):
    """The options AL and SAL share: how long the search runs, how mu is computed and which
    generated w is reported."""

    OWNER: ClassVar[str] = "al option"

    max_iterations: int = setting(
        100, "iterations at most, each planning one new policy", low=1, high=10_000)
    tol: float = setting(
        1e-4, "stop once the margin t changes by at most this (SAL: or the new policy violates "
        "no constraint by more)", low=0.0, high=1e6)
    select: str = setting(
        "max_weight", "the reported w: max_weight: that of the policy with the largest weight "
        "in the mixture of generated policies nearest mu_E (the toolkit's); last: the last "
        "projection's; closest: the one whose own mu is nearest mu_E",
        choices=("max_weight", "last", "closest"))
    horizon: str = setting("matched", HORIZON_MEANING, choices=HORIZONS)


@dataclass(frozen=True)
class ALOptions(Settings):
    """AL's options: the projection's stopping margin and the shared ones."""

    OWNER: ClassVar[str] = "al option"

    epsilon: float = setting(
        1e-3, "stop once the margin t, the norm of mu_E - mu_bar, is at most this", low=0.0,
        high=1e6, open_low=True)
    search: ApprenticeshipOptions = group(ApprenticeshipOptions)


@dataclass(frozen=True)
class SALOptions(Settings):
    """SAL's options: AL's but epsilon (max-margin stops on its own), and the negatives'
    margin."""

    OWNER: ClassVar[str] = "sal option"

    negative_margin: float = setting(
        1.0, "kappa: each negative group must score below mu_E by kappa times the margin t",
        low=0.0, high=1e6, open_low=True)
    search: ApprenticeshipOptions = group(ApprenticeshipOptions)


class _Policies:
    """The policies generated so far: each one's w and feature expectations mu(pi), the
    latter matched to the positive demonstrations (mu_E = ``expert``)."""

    def __init__(self, problem: IRLProblem, horizon: str) -> None:
        self.mdp = problem.mdp
        self.features = problem.features
        self.stats = demonstration_statistics(problem.positive("apprenticeship learning"), horizon)
        self.expert = self.features.T @ self.stats.visits
        self.transition_t = self.mdp.transition_t
        self.weights: list[np.ndarray] = []
        self.mus: list[np.ndarray] = []
        self._last: PolicySolution | None = None

    def add(self, w: np.ndarray) -> np.ndarray:
        """Plan the optimal policy of w . phi (warm-started) and keep w and its mu."""
        self._last = policy_iteration(self.mdp, self.features @ w, self._last)
        visits, _ = policy_visits(
            self.transition_t, self._last.policy, self.stats.start, self.stats.weights
        )
        self.weights.append(w)
        self.mus.append(self.features.T @ visits)
        return self.mus[-1]

    def select(self, select: str) -> tuple[int, np.ndarray]:
        """Index of the reported w (option ``select``) and the policies' mixture weights."""
        points = np.column_stack(self.mus)
        mixture = simplex_least_squares(points, self.expert)
        if select == "last":
            return len(self.weights) - 1, mixture
        if select == "closest":
            distances = np.linalg.norm(points - self.expert[:, None], axis=0)
            return int(np.argmin(distances)), mixture
        return int(np.argmax(mixture)), mixture


class _Projection:
    """Abbeel & Ng's projection: mu_bar steps toward mu_E, w = mu_E - mu_bar, t = |w|; stops
    when t < epsilon or t stops changing (within tol)."""

    def __init__(self, epsilon: float) -> None:
        self.epsilon = epsilon

    def __call__(
        self, policies: _Policies, max_iterations: int, tol: float
    ) -> tuple[int, float, bool]:
        """(iterations, margin t, converged), adding each new w's policy to policies."""
        mu_e, mu_bar = policies.expert, policies.mus[0]
        margin = np.inf
        for iteration in range(1, max_iterations + 1):
            if iteration > 1:
                step = policies.mus[-1] - mu_bar
                denom = float(step @ step)
                if denom > 0:
                    mu_bar = mu_bar + (float(step @ (mu_e - mu_bar)) / denom) * step
            w = mu_e - mu_bar
            previous, margin = margin, float(np.linalg.norm(w))
            if margin <= self.epsilon or abs(previous - margin) <= tol:
                return len(policies.weights) - 1, margin, True
            policies.add(w)
        return len(policies.weights) - 1, margin, False

    def info(self, policies: _Policies, w: np.ndarray) -> dict[str, object]:
        return {}


class _MaxMargin:
    """SAL's step: w is the min-norm point of conv{mu_E - mu_i, (mu_E - mu_g) / kappa}; stops
    when the best response violates no constraint (within tol) or t stops changing."""

    def __init__(self, problem: IRLProblem, negative_margin: float) -> None:
        self.negative = problem.negative()
        self.mu_neg = self.negative.feature_expectations(problem.features)  # (groups, F)
        self.negative_margin = negative_margin

    def __call__(
        self, policies: _Policies, max_iterations: int, tol: float
    ) -> tuple[int, float, bool]:
        """(iterations, margin t, converged), adding each new w's policy to policies."""
        mu_e = policies.expert
        negative_columns = [(mu_e - mu) / self.negative_margin for mu in self.mu_neg]
        margin, iteration = 0.0, 0
        for iteration in range(1, max_iterations + 1):
            diffs = np.column_stack(negative_columns + [mu_e - mu for mu in policies.mus])
            point = diffs @ simplex_least_squares(diffs, np.zeros(len(mu_e)))
            previous, margin = margin, float(np.linalg.norm(point))
            if margin <= 1e-12:  # mu_E lies inside the hull: no separating direction is left
                return iteration, margin, True
            w = point / margin
            if iteration > 1 and abs(previous - margin) <= tol:
                return iteration, margin, True
            if (
                float(w @ (mu_e - policies.add(w))) >= margin - tol
            ):  # the best response violates nothing
                return iteration, margin, True
        return iteration, margin, False

    def info(self, policies: _Policies, w: np.ndarray) -> dict[str, object]:
        return {
            "negative_demonstrations_used": self.negative.total,
            "negative_margins": [float(w @ (policies.expert - mu)) for mu in self.mu_neg],
        }


def _apprenticeship(
    problem: IRLProblem, search: _Projection | _MaxMargin, options: ApprenticeshipOptions
) -> FitResult:
    """AL and SAL alike: the initial policy, the method's search, the reported w (select)."""
    select = options.select
    policies = _Policies(problem, options.horizon)
    first = warm_linear_weights(problem.init, problem.n_features)
    if first is None:
        first = np.random.default_rng(problem.seed).random(problem.n_features)
    policies.add(first)
    iterations, margin, converged = search(policies, options.max_iterations, options.tol)
    chosen, mixture = policies.select(select)
    w = np.array(policies.weights[chosen], dtype=np.float64)
    return problem.linear_result(
        LinearRewardModel(w, 0.0),
        iterations=iterations,
        objective=margin,
        converged=converged,
        info={
            "demonstrations_used": policies.stats.n_demonstrations,
            "select": select,
            "chosen": chosen,
            "mixture": mixture,
            "margin": margin,
            **search.info(policies, w),
        },
    )


@irl_algorithm("al", settings=ALOptions)
def fit(problem: IRLProblem, options: ALOptions) -> FitResult:
    """Abbeel & Ng's projection method on the positive demonstrations."""
    return _apprenticeship(problem, _Projection(options.epsilon), options.search)


@irl_algorithm("sal", settings=SALOptions)
def fit_supervised(problem: IRLProblem, options: SALOptions) -> FitResult:
    """SAL: max-margin AL (AL's options but epsilon), the negatives as extra constraints."""
    return _apprenticeship(problem, _MaxMargin(problem, options.negative_margin), options.search)
