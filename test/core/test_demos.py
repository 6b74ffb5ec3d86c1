"""The proficiency-l sampler and aggregation into counts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from lirl_ros.core.engine.demos import (
    Demonstration,
    DemonstrationCounts,
    proficiency_reward_scale,
    sample_demonstrations,
)
from lirl_ros.core.worlds.objectworld import ObjectWorld


def test_empirical_action_frequencies_match_the_policy() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    demos = sample_demonstrations(world.mdp, world.true_reward, 4000, 8, 1.0, rng=5)
    policy = world.mdp.solve_soft(world.true_reward).policy
    counts = DemonstrationCounts.from_demonstrations(demos, 64, 5, 0.9).state_action[0]
    visited = counts.sum(axis=1) >= 200
    assert visited.sum() >= 10
    # Chi-square goodness of fit per well-visited state; with a fixed seed this is exact.
    p_values = [
        stats.chisquare(counts[s], counts[s].sum() * policy[s]).pvalue
        for s in np.flatnonzero(visited)
    ]
    assert min(p_values) > 1e-4, min(p_values)
    # ...and a wrong policy (uniform) is clearly rejected by the same test.
    uniform = [stats.chisquare(counts[s]).pvalue for s in np.flatnonzero(visited)]
    assert min(uniform) < 1e-6


def test_proficiency_scales_the_reward() -> None:
    assert proficiency_reward_scale(1.0) == pytest.approx(1.0)
    assert proficiency_reward_scale(-1.0) == pytest.approx(-1.0)
    assert proficiency_reward_scale(0.0) == pytest.approx(0.0)
    world = ObjectWorld.generate(8, 2, 1)
    random_demos = sample_demonstrations(world.mdp, world.true_reward, 3000, 4, 0.0, rng=2)
    actions = np.concatenate([d.actions for d in random_demos])
    assert stats.chisquare(np.bincount(actions, minlength=5)).pvalue > 1e-4
    # The inverted demonstrator collects less true reward than the expert.
    expert = sample_demonstrations(world.mdp, world.true_reward, 500, 8, 1.0, rng=3)
    inverted = sample_demonstrations(world.mdp, world.true_reward, 500, 8, -1.0, rng=3)
    mean_reward = lambda ds: np.mean([world.true_reward[d.states].sum() for d in ds])  # noqa: E731
    assert mean_reward(expert) > mean_reward(inverted)


def test_counts_aggregate_by_proficiency_and_stay_bounded() -> None:
    demos = [
        Demonstration([0, 1, 2], [1, 1, 0], 1.0),
        Demonstration([2, 2], [0, 3], -1.0),
        Demonstration([0], [2], 1.0),
    ]
    counts = DemonstrationCounts.from_demonstrations(demos, 4, 5, 0.5)
    np.testing.assert_array_equal(counts.proficiencies, [1.0, -1.0])
    np.testing.assert_array_equal(counts.n_demonstrations, [2, 1])
    assert counts.state_action[0, 0, 1] == 1 and counts.state_action[0, 0, 2] == 1
    assert counts.state_action[1, 2].tolist() == [1, 0, 0, 1, 0]
    np.testing.assert_allclose(counts.discounted_visits[1], [0, 0, 1.5, 0])
    size_before = counts.state_action.nbytes
    for _ in range(500):
        counts.add(Demonstration([3, 3], [4, 4], 1.0))
    assert counts.state_action.nbytes == size_before
    assert counts.total == 503


def test_demonstration_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="length"):
        Demonstration([0, 1], [0], 1.0)
    with pytest.raises(ValueError, match="proficiency"):
        Demonstration([0], [0], 1.5)
    with pytest.raises(ValueError, match="proficiency"):
        Demonstration([0], [0], float("nan"))
    counts = DemonstrationCounts(4, 5, 0.9)
    with pytest.raises(ValueError, match="state index"):
        counts.add(Demonstration([9], [0], 1.0))


def test_sampling_with_a_kept_policy_equals_solving_it_each_time() -> None:
    """Block-by-block samplers (the demonstrator node) pass the policy they solved once."""
    from lirl_ros.core.engine.demos import demonstrator_policy

    world = ObjectWorld.generate(8, 2, 1)
    policy = demonstrator_policy(world.mdp, world.true_reward, -1.0)
    solved = sample_demonstrations(world.mdp, world.true_reward, 5, 6, -1.0, rng=3)
    kept = sample_demonstrations(world.mdp, world.true_reward, 5, 6, -1.0, rng=3, policy=policy)
    for a, b in zip(solved, kept, strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        np.testing.assert_array_equal(a.actions, b.actions)
    flipped = demonstrator_policy(world.mdp, -world.true_reward, 1.0)  # -r at +1 is r at -1
    np.testing.assert_allclose(flipped, policy, atol=1e-12)


def test_good_departures_count_only_demonstrators_rated_above_zero():
    """What experts drive through: groups at or below 0, and unlabelled ones, are left out."""
    demos = [Demonstration(np.array([0, 1, 1]), np.array([0, 0, 1]), 1.0),
             Demonstration(np.array([2, 3]), np.array([0, 0]), -1.0),
             Demonstration(np.array([3]), np.array([0]), 0.0),
             Demonstration(np.array([1, 2]), np.array([1, 1]), 0.5),
             Demonstration.unlabelled(np.array([0]), np.array([0]))]
    counts = DemonstrationCounts.from_demonstrations(demos, 4, 2, 0.9)
    assert counts.good_departures.tolist() == [1, 3, 1, 0]
