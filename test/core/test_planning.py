"""The planning primitives the baselines share (lirl_ros.core.engine.planning)."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, ObjectWorld, sample_demonstrations
from lirl_ros.core.engine.planning import (
    boltzmann_log_likelihood,
    demonstration_statistics,
    horizon_weights,
    policy_iteration,
    policy_visits,
    simplex_least_squares,
)


@pytest.fixture(scope="module")
def world() -> ObjectWorld:
    return ObjectWorld.generate(12, 2, seed=5)


def test_policy_iteration_matches_value_iteration(world) -> None:
    mdp = world.mdp
    reward = world.true_reward
    exact = policy_iteration(mdp, reward)
    reference = mdp.solve_hard(reward)
    np.testing.assert_allclose(exact.v, reference.v, atol=1e-8)
    np.testing.assert_allclose(exact.q, reference.q, atol=1e-8)


def test_policy_iteration_state_action_reward(world) -> None:
    mdp = world.mdp
    reward = np.random.default_rng(0).normal(size=(mdp.n_states, mdp.n_actions))
    v = np.zeros(mdp.n_states)
    for _ in range(600):
        v = (reward + mdp.discount * mdp.expected_next(v)).max(axis=1)
    np.testing.assert_allclose(policy_iteration(mdp, reward).v, v, atol=1e-9)


def test_warm_start_low_rank_evaluation_is_exact(world) -> None:
    """Woodbury-corrected evaluations equal a cold solve, including after many changes."""
    mdp = world.mdp
    rng = np.random.default_rng(1)
    reward = rng.normal(size=mdp.n_states)
    solution = policy_iteration(mdp, reward)
    for _ in range(20):
        reward = reward.copy()
        reward[rng.integers(mdp.n_states)] += rng.normal(scale=2.0)
        solution = policy_iteration(mdp, reward, solution, max_changes=8)
        cold = policy_iteration(mdp, reward)
        np.testing.assert_allclose(solution.q, cold.q, atol=1e-9)


def test_horizon_weights_reproduce_demonstration_mass(world) -> None:
    mdp = world.mdp
    demos = sample_demonstrations(mdp, world.true_reward, 20, length=8, rng=0)
    counts = DemonstrationCounts.from_demonstrations(
        demos, mdp.n_states, mdp.n_actions, mdp.discount
    )
    stats = demonstration_statistics(counts)
    np.testing.assert_allclose(stats.weights, mdp.discount ** np.arange(8))
    # 1 + 0.9 per step, then the 0.6 left of a mass of 2.5 on the last step.
    np.testing.assert_allclose(horizon_weights(2.5, 0.9), [1.0, 0.9, 0.6])
    toolkit = demonstration_statistics(counts, "toolkit")
    np.testing.assert_allclose(toolkit.start, 1.0 / mdp.n_states)
    assert toolkit.weights.sum() == pytest.approx(1.0 / (1.0 - mdp.discount), rel=1e-6)
    with pytest.raises(ValueError, match="horizon"):
        demonstration_statistics(counts, "forever")


def test_policy_visits_match_the_demonstrators_expected_counts(world) -> None:
    """Expected finite-horizon visits of the demonstrators' own policy match many samples."""
    mdp = world.mdp
    policy = mdp.solve_soft(world.true_reward).policy
    demos = sample_demonstrations(mdp, world.true_reward, 4000, length=8, rng=2)
    counts = DemonstrationCounts.from_demonstrations(
        demos, mdp.n_states, mdp.n_actions, mdp.discount
    )
    stats = demonstration_statistics(counts)
    visits, sa_visits = policy_visits(mdp.transition.T.tocsr(), policy, stats.start, stats.weights)
    assert visits.sum() == pytest.approx(stats.visits.sum())
    # A plain dense reference of the finite-horizon recursion, step by step.
    p_pi = np.zeros((mdp.n_states, mdp.n_states))
    for a in range(mdp.n_actions):
        for k in range(mdp.successors.shape[2]):
            np.add.at(p_pi, (np.arange(mdp.n_states), mdp.successors[:, a, k]),
                      policy[:, a] * mdp.probabilities[:, a, k])
    x, expected = stats.start.copy(), np.zeros_like(sa_visits)
    for weight in stats.weights:
        expected += weight * x[:, None] * policy
        x = p_pi.T @ x
    np.testing.assert_allclose(sa_visits, expected, atol=1e-12)
    np.testing.assert_allclose(visits, expected.sum(axis=1), atol=1e-12)
    assert np.abs(visits - stats.visits).sum() < 0.05 * stats.visits.sum()


def test_boltzmann_likelihood_is_a_normalised_log_softmax() -> None:
    q = np.array([[0.0, np.log(3.0)], [1.0, 1.0]])
    counts = np.array([[1.0, 0.0], [0.0, 2.0]])
    value = boltzmann_log_likelihood(q, counts, 1.0)
    assert value == pytest.approx(np.log(0.25) + 2 * np.log(0.5))
    assert boltzmann_log_likelihood(q, counts, 1.0, rows=np.array([1])) == pytest.approx(
        2 * np.log(0.5)
    )


def test_simplex_least_squares_finds_the_convex_combination() -> None:
    points = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    lam = simplex_least_squares(points, np.array([0.25, 0.5]))
    np.testing.assert_allclose(lam, [0.25, 0.25, 0.5], atol=1e-6)
    outside = simplex_least_squares(points, np.array([2.0, 2.0]))  # nearest point (0.5, 0.5)
    np.testing.assert_allclose(points @ outside, [0.5, 0.5], atol=1e-6)
