"""Baselines of issue 6 on a 16x16 objectworld (C = 2, binary features, 64 demonstrations).

Each algorithm must beat the zero reward by a wide margin in hard EVD; the supervised variants
must actually use their negative demonstrations; the samplers must be reproducible from a seed.
Chains are shortened through options so that the file runs in well under a minute.
"""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core import (
    DemonstrationCounts,
    ObjectWorld,
    evd,
    get_algorithm,
    sample_demonstrations,
)
from lirl_ros.core.algorithms.bnpfirl import CompositeRewardModel, ibp_log_prior

N_DEMOS = 64
#: Short chains: enough to beat the zero reward on 16x16, a few seconds each.
FAST = {
    "birl": {"n_samples": 2500, "burn_in": 500},
    "bnpfirl": {"n_sweeps": 4, "burn_in": 1},
}
TINY = {
    "birl": {"n_samples": 300, "burn_in": 100},
    "bnpfirl": {"n_sweeps": 2, "burn_in": 1},
}


def _counts(world: ObjectWorld, positives: int, negatives: int, seed: int) -> DemonstrationCounts:
    mdp = world.mdp
    demos = sample_demonstrations(mdp, world.true_reward, positives, rng=seed)
    demos += sample_demonstrations(
        mdp, world.true_reward, negatives, proficiency=-1.0, rng=seed + 1
    )
    return DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, mdp.discount)


@pytest.fixture(scope="module")
def world() -> ObjectWorld:
    return ObjectWorld.generate(16, 2, seed=0)


@pytest.fixture(scope="module")
def features(world: ObjectWorld) -> np.ndarray:
    return world.features("binary")


@pytest.fixture(scope="module")
def positive_counts(world: ObjectWorld) -> DemonstrationCounts:
    return _counts(world, N_DEMOS, 0, seed=1)


@pytest.fixture(scope="module")
def mixed_counts(world: ObjectWorld) -> DemonstrationCounts:
    negatives = round(0.3 * N_DEMOS)
    return _counts(world, N_DEMOS - negatives, negatives, seed=1)


@pytest.fixture(scope="module")
def zero_evd(world: ObjectWorld) -> float:
    return evd(world.mdp, world.true_reward, np.zeros(world.n_states))


@pytest.mark.parametrize("name", ["al", "mmp", "birl", "bnpfirl"])
def test_positive_only_baselines_beat_zero_reward(
    name, world, features, positive_counts, zero_evd
) -> None:
    result = get_algorithm(name)(world.mdp, features, positive_counts, **FAST.get(name, {}))
    assert result.algorithm == name
    assert result.reward.shape == (world.n_states,) and np.all(np.isfinite(result.reward))
    learned = evd(world.mdp, world.true_reward, result.reward)
    # The zero reward's EVD is ~45 here; every baseline measured well under half of it.
    assert learned < 0.5 * zero_evd, (name, learned, zero_evd)


@pytest.mark.parametrize("name", ["sal", "smmp"])
def test_supervised_baselines_beat_zero_reward_and_use_negatives(
    name, world, features, mixed_counts, zero_evd
) -> None:
    fit = get_algorithm(name)
    with_negatives = fit(world.mdp, features, mixed_counts)
    learned = evd(world.mdp, world.true_reward, with_negatives.reward)
    assert learned < 0.5 * zero_evd, (name, learned, zero_evd)
    assert with_negatives.info["negative_demonstrations_used"] == round(0.3 * N_DEMOS)
    positives_only = fit(world.mdp, features, mixed_counts.subset(lambda level: level > 0))
    assert positives_only.info["negative_demonstrations_used"] == 0
    assert not np.allclose(with_negatives.reward, positives_only.reward)


def test_supervised_margins_rank_negatives_below_positives(world, features, mixed_counts) -> None:
    """SAL's reward values the positives above the negatives; SMMP's hinge holds it there."""
    mu = mixed_counts.feature_expectations(features)
    positive, negative = (
        mu[mixed_counts.proficiencies > 0][0],
        mu[mixed_counts.proficiencies < 0][0],
    )
    for name in ("sal", "smmp"):
        w = get_algorithm(name)(world.mdp, features, mixed_counts).model.weights
        assert w @ positive > w @ negative, name


@pytest.mark.parametrize("name", ["birl", "bnpfirl"])
def test_samplers_are_reproducible_from_seed(name, world, features, positive_counts) -> None:
    fit = get_algorithm(name)
    first = fit(world.mdp, features, positive_counts, seed=3, **TINY[name])
    again = fit(world.mdp, features, positive_counts, seed=3, **TINY[name])
    other = fit(world.mdp, features, positive_counts, seed=4, **TINY[name])
    assert np.array_equal(first.reward, again.reward)
    assert not np.array_equal(first.reward, other.reward)


def test_al_is_reproducible_and_seed_sets_the_initial_policy(
    world, features, positive_counts
) -> None:
    fit = get_algorithm("al")
    first = fit(world.mdp, features, positive_counts, seed=0, max_iterations=5)
    again = fit(world.mdp, features, positive_counts, seed=0, max_iterations=5)
    other = fit(world.mdp, features, positive_counts, seed=1, max_iterations=5)
    assert np.array_equal(first.reward, again.reward)
    assert not np.array_equal(first.reward, other.reward)
    assert first.info["mixture"].sum() == pytest.approx(1.0)


def test_bnpfirl_model_transfers_and_rejects_continuous_features(
    world, features, positive_counts
) -> None:
    result = get_algorithm("bnpfirl")(world.mdp, features, positive_counts, **TINY["bnpfirl"])
    assert isinstance(result.model, CompositeRewardModel)
    np.testing.assert_allclose(result.predict(features), result.reward)
    with pytest.raises(ValueError, match="binary"):
        get_algorithm("bnpfirl")(world.mdp, world.features("continuous"), positive_counts)


def test_ibp_prior_prefers_fewer_composite_features() -> None:
    one = np.zeros((10, 1), dtype=bool)
    one[0, 0] = True
    two = np.zeros((10, 2), dtype=bool)
    two[0, 0] = two[1, 1] = True
    assert ibp_log_prior(one, 1.0) > ibp_log_prior(two, 1.0)
    # alpha = 1, one singleton column among 10 rows: -H_10 + log(9! 0! / 10!) = -H_10 - log 10.
    harmonic = sum(1.0 / i for i in range(1, 11))
    assert ibp_log_prior(one, 1.0) == pytest.approx(-harmonic - np.log(10.0))


def test_baselines_need_positive_demonstrations(world, features, mixed_counts) -> None:
    negatives_only = mixed_counts.subset(lambda level: level < 0)
    for name in ("al", "sal", "mmp", "smmp", "birl", "bnpfirl", "maxent"):
        with pytest.raises(ValueError, match="proficiency > 0"):
            get_algorithm(name)(world.mdp, features, negatives_only)


def test_linear_baselines_warm_start_from_a_matching_linear_fit(
    world, features, positive_counts
) -> None:
    """init= continues from an earlier linear fit's weights, and only from a matching one."""
    from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel, warm_linear_weights

    earlier = FitResult(np.zeros(3), "x", model=LinearRewardModel(np.arange(4.0)))
    weights = warm_linear_weights(earlier, 4)
    np.testing.assert_array_equal(weights, np.arange(4.0))
    weights[0] = 99.0  # a copy: the earlier model is untouched
    assert earlier.model.weights[0] == 0.0
    assert warm_linear_weights(earlier, 5) is None and warm_linear_weights(None, 4) is None
    assert warm_linear_weights(FitResult(np.zeros(3), "x", model=object()), 4) is None
    # MMP with one subgradient step returns its starting point (the iterate after the step is
    # never evaluated, and max_iterations is at least 1): the earlier fit's weights.
    first = get_algorithm("mmp")(world.mdp, features, positive_counts)
    again = get_algorithm("mmp")(world.mdp, features, positive_counts, init=first, max_iterations=1)
    np.testing.assert_array_equal(again.model.weights, first.model.weights)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bnpfirl_beats_the_zero_reward_on_every_seed(seed) -> None:
    """Issue 13: from r = 0 the chain's births are single random proposals, and on some seeds
    it kept (almost) nothing (EVD 32.5 of the zero reward's 42.4 for seed 2 on this world);
    the greedy start gives it features to work from. Full default chains, 45 positive demos."""
    world = ObjectWorld.generate(16, 2, seed=2)
    mdp = world.mdp
    demos = sample_demonstrations(mdp, world.true_reward, 45, 8, 1.0, np.random.default_rng(3))
    counts = DemonstrationCounts.from_demonstrations(
        demos, mdp.n_states, mdp.n_actions, mdp.discount
    )
    zero = evd(mdp, world.true_reward, np.zeros(world.n_states))
    result = get_algorithm("bnpfirl")(mdp, world.features("binary"), counts, seed=seed)
    assert result.info["n_composite"] > 0
    assert evd(mdp, world.true_reward, result.reward) < 0.25 * zero
