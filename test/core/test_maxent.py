"""MaxEnt IRL: gradient against finite differences and accuracy against a zero reward."""

from __future__ import annotations

import numpy as np
from finite_differences import assert_gradient

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.algorithms.maxent import _design, objective
from lirl_ros.core.engine.evd import evd
from lirl_ros.core.engine.mdp import WarmSoftSolver


def test_maxent_gradient_matches_finite_differences() -> None:
    world = ObjectWorld.generate(8, 2, 2)
    demos = sample_demonstrations(world.mdp, world.true_reward, 10, 8, 1.0, rng=0)
    counts = DemonstrationCounts.from_demonstrations(demos, 64, 5, 0.9).state_action[0]
    design = _design(world.features("continuous"))
    params = np.random.default_rng(1).normal(scale=0.3, size=design.shape[1])
    value, gradient = objective(
        params, world.mdp, design, counts, 0.1, WarmSoftSolver(world.mdp, 1e-12)
    )
    assert_gradient(lambda x: objective(x, world.mdp, design, counts, 0.1)[0], gradient, params,
                    rtol=1e-5, atol=1e-6)
    assert np.isfinite(value)


def test_maxent_beats_a_zero_reward_on_16x16_with_64_demonstrations() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    demos = sample_demonstrations(world.mdp, world.true_reward, 64, 8, 1.0, rng=1)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, 0.9)
    result = fit("maxent", world.mdp, world.features(), counts)
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states))
    learned = evd(world.mdp, world.true_reward, result.reward)
    assert learned < 0.5 * zero, (learned, zero)
    # The linear model itself, on rows in another order and on another world's features.
    order = np.random.default_rng(3).permutation(world.n_states)
    np.testing.assert_allclose(result.predict(world.features()[order]), result.reward[order])
    other = ObjectWorld.generate(world.size, 2, 99).features()
    np.testing.assert_allclose(
        result.predict(other), other @ result.model.weights + result.model.bias
    )
