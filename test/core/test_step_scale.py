"""A model's step costs scaled (a coarse start's model made ready for finer cells): the scaled
reward's step cost is alpha times the original's, for a GP and a linear model, and the start
takes the scale under which the expert drives are likeliest."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, fit
from lirl_ros.core.algorithms.step_scale import scaled_reward, start_scale, with_scaled_steps
from lirl_ros.core.engine.goals import DemonstratorOptions
from lirl_ros.core.robotlog.simulate import drive_routes, route_demonstrations
from lirl_ros.core.worlds.zones import zoned_map


def step_cost(reward):
    return np.logaddexp(0.0, -np.asarray(reward))


@pytest.mark.parametrize("alpha", [1.0, 0.45, 0.2, 3.0])
def test_the_scaled_reward_prices_every_step_alpha_times(alpha: float) -> None:
    reward = np.array([-40.0, -3.0, -0.5, 0.0, 0.7, 4.0, 30.0])
    np.testing.assert_allclose(step_cost(scaled_reward(reward, alpha)), alpha * step_cost(reward),
                               rtol=1e-10)
    assert np.all(np.isfinite(scaled_reward(np.array([800.0]), alpha)))  # cost 0 stays finite
    with pytest.raises(ValueError, match="positive"):
        scaled_reward(reward, 0.0)


def drives_world():
    world = zoned_map(40, 24, 2, "terrain", resolution=0.25)
    rng = np.random.default_rng(2)
    demos = (route_demonstrations(world, drive_routes(world, 1.0, 12, rng), 1.0)
             + route_demonstrations(world, drive_routes(world, -1.0, 4, rng), -1.0))
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                     world.mdp.discount)
    return world, counts


@pytest.mark.parametrize("algorithm", ["lirl", "maxent"])
def test_a_scaled_model_predicts_the_scaled_step_costs(algorithm: str) -> None:
    world, counts = drives_world()
    result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=0, scheme="single"
                 ) if algorithm == "lirl" else fit(algorithm, world.mdp, world.feature_matrix,
                                                   counts)
    scaled = with_scaled_steps(result, 0.3, world.feature_matrix)
    predicted = result.model.predict(world.feature_matrix)
    wanted = 0.3 * step_cost(predicted)
    got = step_cost(scaled.model.predict(world.feature_matrix))
    if algorithm == "lirl":  # the inducing outputs hold it (their rows' predictions within
        # the small noise K_uu carries on its diagonal)
        np.testing.assert_allclose(step_cost(scaled.model.u), 0.3 * step_cost(result.model.u),
                                   rtol=1e-10)
        rows = result.model.inducing_features
        np.testing.assert_allclose(step_cost(scaled.model.predict(rows)),
                                   0.3 * step_cost(result.model.predict(rows)), rtol=2e-2)
    # Elsewhere it is the GP's interpolation, or the linear model's least-squares refit.
    error = np.abs(got / wanted - 1.0)[world.free]
    assert np.median(error) < 0.05 and np.percentile(error, 95) < 0.25, (
        np.median(error), np.percentile(error, 95))
    assert scaled.model is not result.model and result.model.predict(
        world.feature_matrix) == pytest.approx(predicted)  # the coarse fit is left as it was


def test_the_start_scale_undoes_a_scale_the_drives_do_not_want() -> None:
    """A model whose steps cost 9 times the fitted model's on a map: of 1, 1/3 and 1/9 the
    start takes 1/9, under which the drives are likeliest; the fitted model keeps 1."""
    world, counts = drives_world()
    fitted = fit("maxent", world.mdp, world.feature_matrix, counts).reward
    options = DemonstratorOptions()
    assert start_scale(fitted, world.mdp, counts, options, 9.0) == 1.0
    assert start_scale(scaled_reward(fitted, 9.0), world.mdp, counts, options, 9.0
                       ) == pytest.approx(1 / 9)
