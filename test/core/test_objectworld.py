"""Objectworld as REFERENCE.md specifies it."""

from __future__ import annotations

import numpy as np

from lirl_ros.core.worlds.objectworld import ObjectWorld


def test_object_density_near_five_percent_over_many_seeds() -> None:
    counts = [len(ObjectWorld.generate(32, 2, seed).objects) for seed in range(40)]
    density = np.mean(counts) / (32 * 32)
    # 40 worlds x 1024 cells: the standard error of the density is about 0.001.
    assert abs(density - 0.05) < 0.005, density


def test_feature_counts() -> None:
    world = ObjectWorld.generate(32, 2, 0)
    assert world.features("binary").shape == (1024, 124)
    assert world.features("continuous").shape == (1024, 4)
    world3 = ObjectWorld.generate(10, 3, 1)
    assert world3.features("binary").shape == (100, 2 * 3 * 9)
    binary = world.features("binary")
    assert set(np.unique(binary)) <= {0.0, 1.0}
    # Indicators are monotone in the threshold: [d < j] implies [d < j + 1].
    thresholds = binary.reshape(1024, 4, 31)
    assert np.all(np.diff(thresholds, axis=2) >= 0)


def test_reward_values_follow_the_rule() -> None:
    objects = np.array([[5, 5, 1, 1], [6, 5, 2, 2], [15, 15, 1, 1]])
    world = ObjectWorld(20, 2, objects)
    reward = world.true_reward.reshape(20, 20)  # [y, x]
    assert reward[5, 5] == 5.0  # on colour 1, one cell from colour 2
    assert reward[15, 15] == -10.0  # near colour 1 only
    assert reward[0, 19] == 0.0
    assert reward[5, 7] == 5.0  # d1 = 2 < 3, d2 = 1 < 2
    assert reward[5, 8] == 0.0  # d1 = 3 is not < 3
    assert reward[7, 5] == -10.0  # d1 = 2, but d2 = sqrt(5) >= 2
    assert set(np.unique(world.true_reward)) <= {-10.0, 0.0, 5.0}


def test_transitions_follow_the_determinism() -> None:
    world = ObjectWorld.generate(4, 2, 0)
    mdp = world.mdp
    interior = 1 * 4 + 1  # (x=1, y=1)
    dense = np.zeros((5, 16))
    for a in range(5):
        np.add.at(dense[a], mdp.successors[interior, a], mdp.probabilities[interior, a])
    assert np.isclose(dense[2, interior + 1], 0.7)  # x+1 as intended
    assert np.isclose(dense[2, interior], 0.075)  # the stay outcome
    corner = 0
    np.testing.assert_allclose(
        np.bincount(mdp.successors[corner, 4], mdp.probabilities[corner, 4], minlength=16)[0],
        0.7 + 0.075 * 2,  # x-1 and y-1 hit walls; stay stays
    )


def test_seeded_generation_is_reproducible() -> None:
    a, b = ObjectWorld.generate(16, 2, 7), ObjectWorld.generate(16, 2, 7)
    np.testing.assert_array_equal(a.objects, b.objects)
    assert not np.array_equal(a.objects, ObjectWorld.generate(16, 2, 8).objects)
