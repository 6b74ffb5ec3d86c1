"""EVD as the toolkit computes it."""

from __future__ import annotations

import numpy as np

from lirl_ros.core.engine.evd import expected_value_difference
from lirl_ros.core.worlds.objectworld import ObjectWorld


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


def test_a_kept_reference_scores_like_a_fresh_evd_and_checks_its_inputs() -> None:
    import pytest

    from lirl_ros.core.engine.evd import EVDReference

    world = ObjectWorld.generate(10, 2, 4)
    reference = EVDReference(world.mdp, world.true_reward)
    rng = np.random.default_rng(5)
    for learned in (world.true_reward, rng.normal(size=world.n_states), np.zeros(world.n_states)):
        assert reference.of(learned) == expected_value_difference(
            world.mdp, world.true_reward, learned
        )
    assert reference.of(world.true_reward).hard == 0.0
    with pytest.raises(ValueError, match="shape"):
        reference.of(np.zeros(3))
    with pytest.raises(ValueError, match="not finite"):
        reference.of(np.full(world.n_states, np.nan))
