"""EVD as the toolkit computes it."""

from __future__ import annotations

import numpy as np

from lirl_ros.core.evd import expected_value_difference
from lirl_ros.core.objectworld import ObjectWorld


def test_evd_of_the_true_reward_is_zero_and_of_zero_is_positive() -> None:
    for seed in range(3):
        world = ObjectWorld.generate(16, 2, seed)
        truth = expected_value_difference(world.mdp, world.true_reward, world.true_reward)
        assert abs(truth.hard) < 1e-9 and abs(truth.soft) < 1e-9
        zero = expected_value_difference(world.mdp, world.true_reward, np.zeros(world.n_states))
        assert zero.hard > 1.0
        # A positive rescaling of the true reward has the same optimal policy.
        scaled = expected_value_difference(world.mdp, world.true_reward, 3.0 * world.true_reward)
        assert abs(scaled.hard) < 1e-9


def test_evd_is_value_difference_from_uniform_start() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    mdp = world.mdp
    result = expected_value_difference(mdp, world.true_reward, -world.true_reward)
    inverted_policy = mdp.solve_hard(-world.true_reward).policy
    optimal_policy = mdp.solve_hard(world.true_reward).policy
    value = lambda p: mdp.value(p, world.true_reward)  # noqa: E731
    assert np.isclose(result.hard, value(optimal_policy) - value(inverted_policy))
    assert result.hard > 0
