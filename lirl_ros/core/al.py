"""Apprenticeship learning (Abbeel & Ng 2004) and its supervised variant SAL.

``fit`` is the projection method of Abbeel & Ng over the feature expectations of the positive
demonstrations (proficiency > 0). Feature expectations mu(pi) are discounted feature counts
over the same horizon and from the same empirical start states as the demonstrations
(``horizon="matched"``, default). ``horizon="toolkit"`` reproduces Levine's toolkit instead,
which compares the demonstrations' 8-step counts with a policy's infinite-horizon occupancy
from a uniform start: measured on 32x32 worlds 0-4 with 64 demonstrations that mismatch alone
moves AL's EVD from ~14 to ~30 and MMP's from ~11 to ~31, the LIRL paper's level.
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
no negative demonstrations SAL is max-margin AL. The reported reward is the final w . phi.
"""

from __future__ import annotations

import time

import numpy as np

from .algorithms import (
    FitResult,
    LinearRewardModel,
    linear_fit_result,
    positive_demonstrations,
    warm_linear_weights,
)
from .demos import DemonstrationCounts
from .mdp import MDP
from .planning import (
    PolicySolution,
    demonstration_statistics,
    policy_iteration,
    policy_visits,
    simplex_least_squares,
)

__all__ = ["fit", "fit_supervised"]


class _FeatureExpectations:
    """mu(pi) of the optimal policy of a linear reward, matched to the positive demos."""

    def __init__(
        self, mdp: MDP, features: np.ndarray, counts: DemonstrationCounts, horizon: str
    ) -> None:
        positive = positive_demonstrations(counts, "apprenticeship learning")
        self.mdp = mdp
        self.features = features
        self.stats = demonstration_statistics(positive, horizon)
        self.expert = features.T @ self.stats.visits
        self.transition_t = mdp.transition_t
        self._last: PolicySolution | None = None

    def of_weights(self, w: np.ndarray) -> np.ndarray:
        self._last = policy_iteration(self.mdp, self.features @ w, self._last)
        visits, _ = policy_visits(
            self.transition_t, self._last.policy, self.stats.start, self.stats.weights
        )
        return self.features.T @ visits


def _initial_weights(n_features: int, seed: int, init: FitResult | None) -> np.ndarray:
    weights = warm_linear_weights(init, n_features)
    return np.random.default_rng(seed).random(n_features) if weights is None else weights


def _check_select(select: str) -> None:
    if select not in ("max_weight", "last", "closest"):
        raise ValueError(f"select must be 'max_weight', 'last' or 'closest', got {select!r}")


def _select(
    select: str, weights: list[np.ndarray], mus: list[np.ndarray], mu_e: np.ndarray
) -> tuple[int, np.ndarray]:
    """Index of the reported w among the generated ones, and the policies' mixture weights."""
    points = np.column_stack(mus)
    mixture = simplex_least_squares(points, mu_e)
    if select == "last":
        return len(weights) - 1, mixture
    if select == "closest":
        return int(np.argmin(np.linalg.norm(points - mu_e[:, None], axis=0))), mixture
    return int(np.argmax(mixture)), mixture


def fit(
    mdp: MDP,
    features: np.ndarray,
    counts: DemonstrationCounts,
    *,
    seed: int = 0,
    init: FitResult | None = None,
    max_iterations: int = 100,
    epsilon: float = 1e-3,
    tol: float = 1e-4,
    select: str = "max_weight",
    horizon: str = "matched",
    **_: object,
) -> FitResult:
    """Abbeel & Ng's projection method on the positive demonstrations."""
    _check_select(select)
    started = time.perf_counter()
    features = np.asarray(features, dtype=np.float64)
    fe = _FeatureExpectations(mdp, features, counts, horizon)
    mu_e = fe.expert
    weights = [_initial_weights(features.shape[1], seed, init)]
    mus = [fe.of_weights(weights[0])]
    mu_bar = mus[0]
    margin, converged = np.inf, False
    for iteration in range(1, max_iterations + 1):
        if iteration > 1:
            step = mus[-1] - mu_bar
            denom = float(step @ step)
            if denom > 0:
                mu_bar = mu_bar + (float(step @ (mu_e - mu_bar)) / denom) * step
        w = mu_e - mu_bar
        previous, margin = margin, float(np.linalg.norm(w))
        if margin <= epsilon or abs(previous - margin) <= tol:
            converged = True
            break
        weights.append(w)
        mus.append(fe.of_weights(w))
    chosen, mixture = _select(select, weights, mus, mu_e)
    return linear_fit_result(
        "al",
        features,
        LinearRewardModel(np.array(weights[chosen], dtype=np.float64), 0.0),
        started,
        iterations=len(weights) - 1,
        objective=margin,
        converged=converged,
        info={
            "demonstrations_used": fe.stats.n_demonstrations,
            "select": select,
            "chosen": chosen,
            "mixture": mixture,
            "margin": margin,
        },
    )


def fit_supervised(
    mdp: MDP,
    features: np.ndarray,
    counts: DemonstrationCounts,
    *,
    seed: int = 0,
    init: FitResult | None = None,
    max_iterations: int = 100,
    tol: float = 1e-4,
    negative_margin: float = 1.0,
    select: str = "max_weight",
    horizon: str = "matched",
    **_: object,
) -> FitResult:
    """SAL: max-margin AL with the negative groups' feature expectations as extra constraints."""
    _check_select(select)
    if negative_margin <= 0:
        raise ValueError(f"negative_margin must be positive, got {negative_margin}")
    started = time.perf_counter()
    features = np.asarray(features, dtype=np.float64)
    fe = _FeatureExpectations(mdp, features, counts, horizon)
    mu_e = fe.expert
    negative = counts.subset(lambda level: level < 0)
    mu_neg = negative.feature_expectations(features)  # (groups, F)
    weights = [_initial_weights(features.shape[1], seed, init)]
    mus = [fe.of_weights(weights[0])]
    negative_columns = [(mu_e - mu) / negative_margin for mu in mu_neg]
    margin, converged, iteration = 0.0, False, 0
    for iteration in range(1, max_iterations + 1):
        diffs = np.column_stack(negative_columns + [mu_e - mu for mu in mus])
        point = diffs @ simplex_least_squares(diffs, np.zeros(len(mu_e)))
        previous, margin = margin, float(np.linalg.norm(point))
        if margin <= 1e-12:  # mu_E lies inside the hull: no separating direction is left
            converged = True
            break
        w = point / margin
        if iteration > 1 and abs(previous - margin) <= tol:
            converged = True
            break
        weights.append(w)
        mus.append(fe.of_weights(w))
        if float(w @ (mu_e - mus[-1])) >= margin - tol:  # the best response violates nothing
            converged = True
            break
    chosen, mixture = _select(select, weights, mus, mu_e)
    return linear_fit_result(
        "sal",
        features,
        LinearRewardModel(np.array(weights[chosen], dtype=np.float64), 0.0),
        started,
        iterations=iteration,
        objective=margin,
        converged=converged,
        info={
            "demonstrations_used": fe.stats.n_demonstrations,
            "negative_demonstrations_used": negative.total,
            "margin": margin,
            "select": select,
            "chosen": chosen,
            "mixture": mixture,
            "negative_margins": [float(weights[chosen] @ (mu_e - mu)) for mu in mu_neg],
        },
    )
