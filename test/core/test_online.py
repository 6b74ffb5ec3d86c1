"""The learner's core (no ROS): when a refit continues from the last fit and when it starts afresh."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lirl_ros.core import ObjectWorld, sample_demonstrations
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.worlds.mapinput import MapSpec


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



def test_no_cold_refit_once_cold_refits_until_demonstrations_were_fitted_cold() -> None:
    learner = OnlineLearner(algorithm="lirl", cold_refits_until=16)
    assert not learner.warm_start_allowed(18, 9)  # 9 < 16: still cold at a doubling
    assert learner.warm_start_allowed(36, 18) and learner.warm_start_allowed(10**6, 16)
    assert not OnlineLearner(algorithm="lirl", cold_refits_until=0).warm_start_allowed(36, 18)
    with pytest.raises(ValueError, match="cold_refits_until"):
        OnlineLearner(algorithm="lirl", cold_refits_until=-1)
    # In a stream: cold at 1, 2, 4, 8, 16 (each doubling), then warm however much more comes.
    world = ObjectWorld.generate(8, 2, 0)
    demos = stream(world)
    learner.set_world(world)
    colds = []
    for demo in demos[:40]:
        feed(learner, [demo])
        if learner.count_due(8):
            learner.refit()
            if not learner.last_fit.info["warm_start"]:
                colds.append(learner.n_demonstrations)
    assert colds == [1, 2, 4, 8, 16]
    assert [r.n_demonstrations for r in learner.history] == [1, 2, 4, 8, 16, 24, 32, 40]


def test_refits_are_due_every_n_and_early_at_powers_of_two() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    demos = stream(world)

    def due_at(early: bool) -> list[int]:
        learner = OnlineLearner(algorithm="lirl")
        learner.set_world(world)
        out = []
        for demo in demos[:20]:
            feed(learner, [demo])
            if learner.count_due(8, early):
                out.append(learner.n_demonstrations)
                learner.accepted_since_fit = 0  # as a refit does, without fitting
        assert not learner.count_due(0)  # 0 = no count trigger at all
        return out

    assert due_at(True) == [1, 2, 4, 8, 16]
    assert due_at(False) == [8, 16]


def test_inputs_held_before_any_world_are_bounded_by_size_too() -> None:
    """A few huge demonstrations before any world cannot fill memory: the held values are
    bounded (MAX_PENDING_VALUES) besides their count, and the refusal is counted."""
    from lirl_ros.core.online import learner as online

    learner = OnlineLearner(algorithm="lirl")
    half = online.MAX_PENDING_VALUES // 4  # states and actions: half the budget per message
    big = demo_message(np.zeros(half, np.int32), np.zeros(half, np.int32), sequence=0)
    assert learner.receive_demonstration(big) is None
    assert learner.receive_demonstration(demo_message(np.zeros(half, np.int32),
                                         np.zeros(half, np.int32), sequence=1)) is None
    rejection = learner.receive_demonstration(demo_message([0, 1], [0], sequence=2))
    assert rejection is not None and "held values" in rejection.reason
    assert learner.n_pending == 2 and learner.rejected["no world"] == 1


# ------------------------------------------------------------------ hostile or careless input
def world_message(size: int, world_id: str = "") -> SimpleNamespace:
    """An ObjectWorld message as any reader decodes it (attributes only)."""
    return SimpleNamespace(width=size, height=size, n_colors=2, determinism=0.7, discount=0.9,
                           seed=0, feature_kind="binary", world_id=world_id, objects=[],
                           header=SimpleNamespace(frame_id="map"))


def demo_message(states, actions, proficiency=1.0, world_id="", who="d", sequence=0):
    return SimpleNamespace(states=np.asarray(states, np.int32),
                           actions=np.asarray(actions, np.int32), proficiency=proficiency,
                           world_id=world_id, demonstrator_id=who, sequence=sequence)


def test_a_huge_world_is_refused_before_anything_is_built() -> None:
    learner = OnlineLearner(algorithm="maxent")
    update = learner.receive_world(world_message(100_000))
    assert update.world is None and "limit of 2..128" in update.problem
    assert learner.world is None and learner.unusable_worlds
    huge_map = SimpleNamespace(
        header=SimpleNamespace(frame_id="map"), data=b"",
        info=SimpleNamespace(width=100_000, height=100_000, resolution=0.1,
                             origin=SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                                                    orientation=SimpleNamespace(
                                                        x=0.0, y=0.0, z=0.0, w=1.0))))
    mapped = OnlineLearner(algorithm="maxent", map_spec=MapSpec())
    assert "limit of 250000 cells" in mapped.receive_map(huge_map).problem
    # the learner still takes a world it can hold
    assert learner.receive_world(world_message(8)).new


def test_proficiencies_are_grouped_and_their_number_bounded() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    learner = OnlineLearner(algorithm="maxent", max_proficiency_groups=4)
    learner.set_world(world)
    rng = np.random.default_rng(0)
    for i, level in enumerate(rng.uniform(-1, 1, 3000)):
        learner.receive_demonstration(demo_message([0], [1], float(level), world.world_id,
                                                   sequence=i))
    assert len(learner.counts.proficiencies) == 4  # a refit solves at most 4 groups
    assert learner.rejected["too many proficiency groups"] == 3000 - learner.n_demonstrations
    # labels closer than the resolution are one group
    grouped = OnlineLearner(algorithm="maxent")
    grouped.set_world(world)
    for level in (0.501, 0.499, 0.5, 1.0, -1.0):
        assert grouped.add([0], [1], level, world.world_id) is None
    assert sorted(grouped.counts.proficiencies) == [-1.0, 0.5, 1.0]


def test_too_long_and_duplicate_demonstrations_are_rejected_and_counted() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    learner = OnlineLearner(algorithm="maxent")
    learner.set_world(world)
    long = np.zeros(1_000_000, dtype=np.int32)
    assert "too long" in learner.receive_demonstration(
        demo_message(long, long, 1.0, world.world_id)).reason
    for _ in range(50):
        learner.receive_demonstration(demo_message([0, 1], [2, 0], 1.0, world.world_id,
                                                   who="alice", sequence=7))
    assert learner.n_demonstrations == 1 and learner.rejected["duplicate"] == 49
    big_id = "w" * 1_000_000
    reason = learner.receive_demonstration(demo_message([0], [1], 1.0, big_id)).reason
    assert len(reason) < 300 and len(learner.last_rejection) < 300


def test_world_policy_first_keeps_the_first_world() -> None:
    first, second = ObjectWorld.generate(8, 2, 0), ObjectWorld.generate(8, 2, 1)
    learner = OnlineLearner(algorithm="maxent", world_policy="first")
    assert learner.set_world(first)
    learner.add([0, 1], [2, 0], 1.0, first.world_id)
    assert not learner.set_world(second)  # a second simulator does not take over
    assert learner.world_id == first.world_id and learner.n_demonstrations == 1
    assert learner.ignored_worlds[second.world_id] == 1
    named = OnlineLearner(algorithm="maxent", world_policy=second.world_id)
    assert not named.set_world(first) and named.set_world(second)
    with pytest.raises(ValueError, match="max_proficiency_groups"):
        OnlineLearner(algorithm="maxent", max_proficiency_groups=0)


def test_a_running_fit_stops_when_the_world_changes_and_on_cancel() -> None:
    import threading
    import time

    world = ObjectWorld.generate(32, 2, 0)
    learner = OnlineLearner(algorithm="lirl")  # the full restart scheme: seconds of work
    learner.set_world(world)
    for demo in sample_demonstrations(world.mdp, world.true_reward, 120, 8, 1.0, rng=1):
        learner.add(demo.states, demo.actions, 1.0, world.world_id)
    reports = []
    fit = threading.Thread(target=lambda: reports.append(learner.refit()))
    fit.start()
    time.sleep(0.3)
    changed = time.monotonic()
    learner.set_world(ObjectWorld.generate(32, 2, 1))
    fit.join(10.0)
    assert not fit.is_alive() and time.monotonic() - changed < 2.0
    assert not reports[0].ok and "cancelled" in reports[0].message
    assert learner.reward is None  # nothing of the old world leaks into the new one
    # cancel() stops a fit of the current world; the learner then fits as usual
    for demo in sample_demonstrations(learner.world.mdp, learner.world.true_reward, 60, 8, 1.0,
                                      rng=2):
        learner.add(demo.states, demo.actions, 1.0, learner.world_id)
    fit = threading.Thread(target=lambda: reports.append(learner.refit()))
    fit.start()
    time.sleep(0.3)
    learner.cancel()
    fit.join(10.0)
    assert not fit.is_alive() and "cancelled" in reports[1].message
    quick = OnlineLearner(algorithm="maxent")
    quick.set_world(world)
    quick.add([0, 1], [2, 0], 1.0, world.world_id)
    assert quick.refit().ok


def test_with_estimate_proficiency_labels_may_be_missing_and_demonstrators_are_bounded() -> None:
    world = ObjectWorld.generate(8, 2, 0)
    plain = OnlineLearner(algorithm="lirl")
    plain.set_world(world)
    reason = plain.receive_demonstration(demo_message([0, 1], [2, 0], float("nan"),
                                                      world.world_id)).reason
    assert "estimate_proficiency" in reason
    learner = OnlineLearner(algorithm="lirl", max_proficiency_groups=3,
                            options={"estimate_proficiency": True, "scheme": "single"})
    learner.set_world(world)
    demos = sample_demonstrations(world.mdp, world.true_reward, 12, 8, 1.0, rng=4)
    for i, demo in enumerate(demos):
        who = ("alice", "bob", "carol")[i % 3]
        label = float("nan") if who == "carol" else 1.0
        assert learner.receive_demonstration(
            demo_message(demo.states, demo.actions, label, world.world_id, who, i)) is None
    assert "too many demonstrators" in learner.receive_demonstration(
        demo_message([0, 1], [2, 0], 1.0, world.world_id, "dave", 99)).reason
    report = learner.refit()
    assert report.ok, report.message
    estimates = learner.proficiency_estimates()
    assert set(estimates) == {"alice", "bob", "carol"}
    assert estimates["carol"]["given"] is None and estimates["alice"]["given"] == 1.0


def test_occupancy_values_out_of_range_are_refused_before_any_cast() -> None:
    from lirl_ros.core.io import messages

    origin = SimpleNamespace(position=SimpleNamespace(x=0.0, y=0.0),
                             orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0))
    info = SimpleNamespace(width=2, height=1, resolution=1.0, origin=origin)
    with pytest.raises(ValueError, match="-1..100"):  # 255 and 356 would wrap to -1 and 100
        messages.grid_from_msg(SimpleNamespace(info=info, data=[255, 356],
                                               header=SimpleNamespace(frame_id="map")))
