"""Fits past refused steps: an objective that cannot be evaluated somewhere (path sums out of
float range) returns REFUSED_VALUE there; the fit must end at the best point it evaluated,
not where L-BFGS's line search wandered after the refusal, and a run that meets no refusal is
scipy's own."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from lirl_ros.core.algorithms.results import REFUSED_VALUE, minimize_past_refusals


def walled_bowl(x: np.ndarray) -> tuple[float, np.ndarray]:
    """A bowl centred at (4, 4), refused beyond x0 + x1 > 1: its best point is (0.5, 0.5) on
    the wall, and L-BFGS's first step from 0 crosses the wall."""
    if x[0] + x[1] > 1.0:
        return REFUSED_VALUE, np.zeros_like(x)
    return float(np.sum((x - 4.0) ** 2)), 2.0 * (x - 4.0)


def test_a_fit_that_meets_refusals_backs_off_to_the_best_point_at_the_wall() -> None:
    evaluated: list[float] = []

    def recorded(x: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = walled_bowl(x)
        evaluated.append(value)
        return value, gradient

    result = minimize_past_refusals(recorded, np.zeros(2), method="L-BFGS-B")
    assert REFUSED_VALUE in evaluated  # the wall was met
    assert result.fun == min(evaluated) == walled_bowl(result.x)[0]
    assert result.x == pytest.approx([0.5, 0.5], abs=1e-4)
    # scipy alone stalls where it began: the 1e30 wall makes its line search's step ~1e-30.
    stalled = minimize(walled_bowl, np.zeros(2), jac=True, method="L-BFGS-B")
    assert stalled.fun > result.fun + 5.0


def test_a_run_without_refusals_is_scipy_s_own() -> None:
    def bowl(x: np.ndarray) -> tuple[float, np.ndarray]:
        return float(np.sum((x - 1.0) ** 2 * np.arange(1, 4))), 2.0 * (x - 1.0) * np.arange(1, 4)

    ours = minimize_past_refusals(bowl, np.zeros(3), method="L-BFGS-B")
    plain = minimize(bowl, np.zeros(3), jac=True, method="L-BFGS-B")
    assert np.array_equal(ours.x, plain.x) and ours.fun == plain.fun and ours.nit == plain.nit


@pytest.mark.parametrize("algorithm", ["maxent", "lirl"])
def test_goal_directed_fits_of_exact_planners_end_finite(algorithm: str) -> None:
    """Drives planned exactly on a hidden cost ask for an ever larger cost scale, until the
    path sums leave float range; the fit still ends at finite rewards that route well."""
    from lirl_ros.core import DemonstrationCounts, fit
    from lirl_ros.core.robotlog.simulate import driven_demonstrations
    from lirl_ros.core.worlds.validation import random_pairs, route_regret, routes_on
    from lirl_ros.core.worlds.zones import zoned_map

    world = zoned_map(40, 24, 1, "rooms", resolution=0.25, moves=8)
    rng = np.random.default_rng(3)
    demos = driven_demonstrations(world, 12, rng)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                     world.mdp.discount)
    result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=0,
                 demonstrator_model="goal")
    assert np.all(np.isfinite(result.reward)) and np.abs(result.reward).max() < 1e6
    hidden = routes_on(world, world.true_reward)
    pairs = random_pairs(world, 10, rng, hidden)
    regret, _ = route_regret(world, result.reward, hidden, pairs)
    shortest, _ = route_regret(world, np.zeros(world.n_states), hidden, pairs)
    assert regret < shortest
