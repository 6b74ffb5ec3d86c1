"""LIRL: objective gradient, equivalence with GPIRL, and the paper's claims on small worlds."""

from __future__ import annotations

import numpy as np
import pytest
from finite_differences import assert_gradient

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.algorithms.lirl import (
    LIRLObjective,
    inverse_powers,
    robust_cholesky,
    select_inducing_states,
)
from lirl_ros.core.engine.evd import evd


def counts_for(world, positive: int, negative: int, seed: int, extra=()):
    demos = sample_demonstrations(world.mdp, world.true_reward, positive, 8, 1.0, rng=seed)
    demos += sample_demonstrations(world.mdp, world.true_reward, negative, 8, -1.0, rng=seed + 1)
    for i, (count, proficiency) in enumerate(extra):
        demos += sample_demonstrations(
            world.mdp, world.true_reward, count, 8, proficiency, rng=seed + 2 + i
        )
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)


def test_full_objective_gradient_matches_finite_differences() -> None:
    world = ObjectWorld.generate(8, 2, 3)
    features = world.features("binary")
    counts = counts_for(world, 6, 4, 1, extra=[(3, 0.4), (2, -0.3)])
    rng = np.random.default_rng(0)
    inducing = select_inducing_states(counts, features, rng, 20)
    leverage = np.where(np.arange(len(inducing)) % 3 == 0, 0.5, 1.0)  # mixed inducing leverages
    objective = LIRLObjective(world.mdp, features, counts, inducing, leverage, solver_tol=1e-12)
    params = np.concatenate(
        [rng.normal(size=len(inducing)), [np.log(2.0)], rng.normal(-1.0, 0.5, features.shape[1])]
    )
    _, gradient, _ = objective.evaluate(params)
    assert_gradient(lambda x: objective.evaluate(x)[0], gradient, params)  # u, beta, lambda


@pytest.mark.parametrize("multiplicity", [False, True])
def test_the_objective_with_a_learned_level_matches_finite_differences(multiplicity) -> None:
    """reward_level=learned: a constant kernel part, its log c the last hyperparameter."""
    world = ObjectWorld.generate(8, 2, 3)
    features = world.features("binary")
    counts = counts_for(world, 6, 4, 1, extra=[(3, 0.4)])
    rng = np.random.default_rng(0)
    inducing = select_inducing_states(counts, features, rng, 20)
    extra = {"inducing_multiplicity": rng.integers(1, 4, len(inducing)).astype(float)} \
        if multiplicity else {}
    objective = LIRLObjective(world.mdp, features, counts, inducing, 1.0, solver_tol=1e-12,
                              learned_level=True, **extra)
    params = np.concatenate([rng.normal(size=len(inducing)), [np.log(2.0)],
                             rng.normal(-1.0, 0.5, features.shape[1]), [np.log(3.0)]])
    assert len(params) == objective.n_base
    _, gradient, _ = objective.evaluate(params)
    assert_gradient(lambda x: objective.evaluate(x)[0], gradient, params)


def test_lirl_with_only_experts_equals_gpirl_exactly() -> None:
    world = ObjectWorld.generate(8, 2, 4)
    counts = counts_for(world, 12, 0, 2)
    options = dict(scheme="single", seed=3)
    lirl = fit("lirl", world.mdp, world.features(), counts, **options)
    gpirl = fit("gpirl", world.mdp, world.features(), counts, **options)
    np.testing.assert_array_equal(lirl.reward, gpirl.reward)


def test_gpirl_ignores_non_expert_demonstrations() -> None:
    world = ObjectWorld.generate(8, 2, 4)
    with_negatives = counts_for(world, 12, 6, 2)
    experts_only = counts_for(world, 12, 0, 2)
    a = fit("gpirl", world.mdp, world.features(), with_negatives, scheme="single")
    b = fit("gpirl", world.mdp, world.features(), experts_only, scheme="single")
    np.testing.assert_array_equal(a.reward, b.reward)
    assert a.info["demonstrations_used"] == 12


def test_inducing_sets_follow_the_toolkit_the_cap_and_the_random_extras() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    features = world.features("binary")
    few, many = counts_for(world, 2, 0, 5), counts_for(world, 20, 10, 6)
    visited = [np.flatnonzero(c.state_action.sum(axis=(0, 2))) for c in (few, many)]
    assert len(visited[0]) < 64 < len(visited[1])
    rng = np.random.default_rng
    # The toolkit: all visited states, random unvisited ones up to 64, none beyond.
    small = select_inducing_states(few, features, rng(0))
    assert len(small) == 64 and set(visited[0]) <= set(small)
    np.testing.assert_array_equal(select_inducing_states(many, features, rng(0)), visited[1])
    # max_inducing: a cut of the visited set, every distinct visited feature vector kept first.
    cap = len(visited[1]) - 10
    assert cap > 64
    capped = select_inducing_states(many, features, rng(0), max_inducing=cap)
    assert len(capped) == cap and set(capped) <= set(visited[1])
    distinct_visited = np.unique(features[visited[1]], axis=0)
    assert len(distinct_visited) <= cap  # so the cut keeps every distinct visited input
    assert len(np.unique(features[capped], axis=0)) == len(distinct_visited)
    # random_inducing: that many random unvisited states on top, however many are visited.
    extended = select_inducing_states(many, features, rng(0), random_inducing=30)
    assert len(extended) == len(visited[1]) + 30 and set(visited[1]) <= set(extended)
    result = fit("gpirl", world.mdp, features, many, random_inducing=30, scheme="single")
    experts = np.flatnonzero(many.subset(lambda level: level == 1.0).state_action.sum(axis=(0, 2)))
    assert result.info["inducing_points"] == max(64, len(experts) + 30)
    for bad in (-1, 2.5):
        with pytest.raises(ValueError, match="random_inducing"):
            fit("lirl", world.mdp, features, many, random_inducing=bad, scheme="single")


def test_robust_cholesky_survives_a_singular_matrix() -> None:
    singular = np.full((5, 5), 2.0)  # identical inputs: a rank-one kernel matrix
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(singular)
    chol, jitter = robust_cholesky(singular)
    assert jitter > 0 and np.all(np.isfinite(chol))
    np.testing.assert_allclose(chol @ chol.T, singular + jitter * np.eye(5), atol=1e-12)
    exact, none = robust_cholesky(np.eye(3) * 4.0)
    assert none == 0.0 and np.allclose(exact, 2.0 * np.eye(3))


@pytest.mark.parametrize("size", [9, 600])  # both branches (potri; trtri + trmm + syrk)
def test_inverse_powers_are_the_symmetric_inverse_and_its_cube(size: int) -> None:
    rng = np.random.default_rng(11)
    half = rng.normal(size=(size, size))
    matrix = half @ half.T + size * np.eye(size)
    inverse, cubed = inverse_powers(np.linalg.cholesky(matrix))
    expected = np.linalg.inv(matrix)
    np.testing.assert_allclose(inverse, expected, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(cubed, expected @ expected @ expected, rtol=1e-8, atol=1e-16)
    np.testing.assert_array_equal(inverse, inverse.T)
    np.testing.assert_allclose(cubed, cubed.T, rtol=1e-12, atol=1e-20)

def test_warm_start_refit_continues_from_the_previous_model() -> None:
    world = ObjectWorld.generate(12, 2, 5)
    features = world.features()
    first = counts_for(world, 16, 6, 7)
    result = fit("lirl", world.mdp, features, first, scheme="single")
    more = first.copy()
    for demo in sample_demonstrations(world.mdp, world.true_reward, 8, 8, 1.0, rng=99):
        more.add(demo)
    warm = fit("lirl", world.mdp, features, more, init=result)
    assert warm.info["warm_start"]
    assert set(result.model.inducing_states) <= set(warm.model.inducing_states)
    cold = fit("lirl", world.mdp, features, more, scheme="single")
    assert warm.objective >= cold.objective - 1.0  # as good an optimum (up to a local one)
    assert np.all(np.isfinite(warm.reward))


def test_model_transfers_and_reports_variance() -> None:
    world = ObjectWorld.generate(12, 2, 6)
    result = fit("lirl", world.mdp, world.features(), counts_for(world, 20, 8, 3), scheme="single")
    order = np.random.default_rng(4).permutation(world.n_states)  # rows in another order
    np.testing.assert_allclose(result.predict(world.features()[order]), result.reward[order])
    other = ObjectWorld.generate(12, 2, 60)
    transferred = result.predict(other.features())
    assert transferred.shape == (other.n_states,) and np.all(np.isfinite(transferred))
    assert result.variance.shape == (world.n_states,) and np.all(result.variance >= 0)
    inducing = result.model.inducing_states
    others = np.setdiff1d(np.arange(world.n_states), inducing)
    assert result.variance[inducing].mean() < result.variance[others].mean()


@pytest.mark.slow
def test_negative_demonstrations_help_on_16x16() -> None:
    """The paper's claim: LIRL with 30% negatives beats GPIRL with the same number of positives."""
    lirl_evd, gpirl_evd, negative_only, zero = [], [], [], []
    for seed in range(4):
        world = ObjectWorld.generate(16, 2, seed)
        features = world.features()
        mixed = counts_for(world, 14, 6, 10 * seed)
        positive = counts_for(world, 20, 0, 10 * seed)
        lirl_evd.append(
            evd(
                world.mdp,
                world.true_reward,
                fit("lirl", world.mdp, features, mixed, scheme="single").reward,
            )
        )
        gpirl_evd.append(
            evd(
                world.mdp,
                world.true_reward,
                fit("gpirl", world.mdp, features, positive, scheme="single").reward,
            )
        )
        negatives = counts_for(world, 0, 30, 10 * seed + 5)
        negative_only.append(
            evd(
                world.mdp,
                world.true_reward,
                fit("lirl", world.mdp, features, negatives, scheme="single").reward,
            )
        )
        zero.append(evd(world.mdp, world.true_reward, np.zeros(world.n_states)))
    assert np.mean(lirl_evd) < np.mean(gpirl_evd), (lirl_evd, gpirl_evd)
    assert np.mean(negative_only) < np.mean(zero), (negative_only, zero)
