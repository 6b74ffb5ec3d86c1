"""The learner's core (no ROS): when a refit continues from the last fit and when it starts afresh."""

from __future__ import annotations

import numpy as np

from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.online import OnlineLearner


def stream(world: ObjectWorld) -> list:
    """Three experts, then one inverted-reward demonstrator, as the default session sends them."""
    positives = sample_demonstrations(world.mdp, world.true_reward, 60, 8, 1.0, rng=1)
    negatives = sample_demonstrations(world.mdp, world.true_reward, 20, 8, -1.0, rng=2)
    return [d for i in range(20) for d in (*positives[3 * i : 3 * i + 3], negatives[i])]


def feed(learner: OnlineLearner, demonstrations: list) -> None:
    for demo in demonstrations:
        assert learner.add(demo.states, demo.actions, demo.proficiency, learner.world_id) is None


def test_a_refit_after_the_data_doubled_since_the_last_cold_fit_starts_afresh() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    demos = stream(world)
    learner = OnlineLearner(algorithm="lirl")
    learner.set_world(world)
    feed(learner, demos[:1])
    first = learner.refit()
    assert first.ok and first.evd > 10.0  # one demonstration: a poor reward
    feed(learner, demos[1:9])
    assert not learner.warm_start_allowed(9, learner.last_cold_demonstrations)
    second = learner.refit()
    assert not learner.last_fit.info["warm_start"]  # 9 >= 2 x 1: restarts, not the old basin
    assert second.evd < 1.0 and learner.last_cold_demonstrations == 9
    feed(learner, demos[9:17])
    assert learner.warm_start_allowed(17, learner.last_cold_demonstrations)
    third = learner.refit()
    assert learner.last_fit.info["warm_start"] and third.evd < 1.0
    assert learner.last_cold_demonstrations == 9  # a warm fit leaves the count of the cold one
    feed(learner, demos[17:18])
    assert not learner.warm_start_allowed(18, learner.last_cold_demonstrations)
    # Frequent refits still go cold at each doubling: from 9, at 18 (not at 10, 11, ...).
    assert learner.warm_start_allowed(10, 9) and learner.warm_start_allowed(17, 9)
    # Without the rule (0) the 9-demonstration refit continues from the 1-demonstration fit.
    unlimited = OnlineLearner(algorithm="lirl", cold_refit_growth=0.0)
    unlimited.set_world(world)
    feed(unlimited, demos[:1])
    unlimited.refit()
    feed(unlimited, demos[1:9])
    unlimited.refit()
    assert unlimited.last_fit.info["warm_start"]
    np.testing.assert_array_equal(learner.history[0].evd, unlimited.history[0].evd)
