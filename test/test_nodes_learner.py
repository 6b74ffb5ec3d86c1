"""learner alone over DDS: a finite reward and a status from demonstrations; bad input; failures.

A test node plays the simulator and the demonstrators, publishing the inputs, and asserts on
what the learner publishes back.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import LearnerStatus, RewardGrid  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from nav_msgs.msg import OccupancyGrid  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402

from lirl_ros.core import (  # noqa: E402
    ObjectWorld,
    evd,  # noqa: E402
    sample_demonstrations,
)
from lirl_ros.core.algorithms.registry import (  # noqa: E402
    ALGORITHMS,
    FitResult,
    parse_options,  # noqa: E402
)
from lirl_ros.core.io import messages  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    DEMONSTRATIONS_TOPIC,
    REWARD_MAP_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    TRUE_REWARD_TOPIC,
    WORLD_TOPIC,
)


class Inputs:
    """The probe's publishers: world and truth (latched), demonstrations."""

    def __init__(self, node, world: ObjectWorld) -> None:
        self.world = world
        self.world_msg = convert.world_to_msg(world)
        self.world_id = self.world_msg.world_id
        self.world_pub = node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        self.truth_pub = node.create_publisher(RewardGrid, TRUE_REWARD_TOPIC, qos.LATCHED)
        self.demo_pub = node.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                              qos.DEMONSTRATIONS_PUBLISHER)
        self.sequence = 0

    def publish_world(self) -> None:
        self.world_pub.publish(self.world_msg)
        self.truth_pub.publish(convert.reward_to_msg(
            self.world.true_reward, self.world.geometry, self.world_id, "true"))

    def publish_raw(self, states, actions, proficiency=1.0, world_id=None) -> None:
        self.demo_pub.publish(convert.demonstration_to_msg(
            np.asarray(states), np.asarray(actions), proficiency,
            self.world_id if world_id is None else world_id, "probe", self.sequence))
        self.sequence += 1

    def publish_sampled(self, count: int, proficiency: float, seed: int) -> None:
        for demo in sample_demonstrations(self.world.mdp, self.world.true_reward, count, 8,
                                          proficiency, np.random.default_rng(seed)):
            self.publish_raw(demo.states, demo.actions, proficiency)


def _learner(context, **parameters) -> Learner:
    return Learner(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in parameters.items()])


def test_parse_options():
    assert parse_options("") == {}
    assert parse_options("scheme=single, restarts=3 tol=1e-3 flag=true") == {
        "scheme": "single", "restarts": 3, "tol": 1e-3, "flag": True}
    with pytest.raises(ValueError):
        parse_options("restarts")
    # Checked against the algorithm's own options: a misspelt one is an error, not ignored.
    assert parse_options("random_inducing=128 scheme=single", "gpirl") == {
        "random_inducing": 128, "scheme": "single"}
    with pytest.raises(ValueError, match="'random_inducng'.*random_inducing"):
        parse_options("random_inducng=128", "lirl")
    with pytest.raises(ValueError, match="no option 'inducing_leverage'"):
        parse_options("inducing_leverage=0.5", "gpirl")  # GPIRL fixes it at +1
    with pytest.raises(ValueError, match="no option 'scheme'"):
        parse_options("scheme=single", "maxent")
    assert parse_options("inducing_leverage=0.5", "lirl") == {"inducing_leverage": 0.5}
    with pytest.raises(ValueError, match="no option 'seed'"):
        parse_options("seed=3", "lirl")  # the seed parameter / --seed set it


def test_learner_publishes_a_finite_reward_map_and_status_with_evd(rclpy_context):
    world = ObjectWorld.generate(8, 2, 0)
    zero_evd = evd(world.mdp, world.true_reward, np.zeros(world.n_states))
    learner = _learner(rclpy_context, options="scheme=single", refit_every_n=12,
                       refit_period=0.5, status_period=0.2)
    probe = rclpy.create_node("probe", context=rclpy_context)
    inputs = Inputs(probe, world)
    rewards = Collector(probe, RewardGrid, REWARD_TOPIC, qos.LATCHED)
    maps = Collector(probe, OccupancyGrid, REWARD_MAP_TOPIC, qos.LATCHED)
    statuses = Collector(probe, LearnerStatus, STATUS_TOPIC, qos.STATUS)
    with Spinner(rclpy_context, learner, probe, threads=2):
        inputs.publish_world()
        assert statuses.wait(10.0, lambda s: s.world_id == inputs.world_id) is not None
        inputs.publish_sampled(18, 1.0, seed=1)
        inputs.publish_sampled(6, -1.0, seed=2)
        # A fit on all 24 follows (count trigger, then the period one for the remainder).
        reward = rewards.wait(30.0, lambda r: r.n_demonstrations == 24)
        assert reward is not None, statuses.last
        status = statuses.wait(5.0, lambda s: s.refits == learner.refits >= 1
                               and s.demonstrations_total == 24 and s.message == "ok")
        assert status is not None, statuses.last
        data = messages.reward_from_msg(reward).reward
        assert data.shape == (64,) and np.all(np.isfinite(data))
        assert reward.world_id == inputs.world_id and reward.source == "lirl"
        assert len(reward.variance) == 64 and np.all(np.isfinite(np.array(reward.variance)))
        grid = maps.wait(5.0, lambda g: g.header.stamp == reward.header.stamp)  # same refit
        assert grid is not None and (grid.info.width, grid.info.height) == (8, 8)
        values = np.array(grid.data)
        # the fixed default scale: -10 -> 0, 5 -> 99, clipped; the same cells as the reward
        expected = np.clip(np.rint(99 * (data - -10.0) / 15.0), 0, 99)
        np.testing.assert_array_equal(values, expected)
        assert (reward.info.width, reward.info.height, reward.info.resolution) == (8, 8, 1.0)
        # status: counts per proficiency, EVD against the published truth, fit figures
        groups = dict(zip(status.proficiencies, status.demonstrations_per_proficiency))
        assert groups == {1.0: 18, -1.0: 6}
        assert status.rejected_total == 0 and status.message == "ok"
        assert status.has_evd and math.isfinite(status.evd) and status.evd < 0.25 * zero_evd
        assert status.fit_seconds > 0 and status.iterations > 0
        # which refits start warm: the last one's start, and no held-out judge without holdout
        assert status.refit_start in ("warm", "cold") and math.isnan(status.held_out_nll)
        assert math.isfinite(status.objective) and status.algorithm == "lirl"
        # the published reward is the core's (float32 on the wire), and the status its EVD
        np.testing.assert_allclose(data, learner.core.state().reward, rtol=1e-6, atol=1e-6)
        learned = learner.core.state().reward
        assert evd(world.mdp, world.true_reward, learned) == pytest.approx(status.evd)
        # a late subscriber still gets the latest reward (latched)
        late = Collector(probe, RewardGrid, REWARD_TOPIC, qos.LATCHED)
        assert late.wait(5.0) is not None


def test_every_malformed_demonstration_is_rejected_counted_and_the_learner_still_fits(
    rclpy_context,
):
    world = ObjectWorld.generate(8, 2, 2)
    learner = _learner(rclpy_context, algorithm="maxent", refit_every_n=8, refit_period=0.0,
                       status_period=0.1)
    probe = rclpy.create_node("probe", context=rclpy_context)
    inputs = Inputs(probe, world)
    rewards = Collector(probe, RewardGrid, REWARD_TOPIC, qos.LATCHED)
    statuses = Collector(probe, LearnerStatus, STATUS_TOPIC, qos.STATUS)
    with Spinner(rclpy_context, learner, probe, threads=2):
        assert statuses.wait(10.0) is not None
        inputs.publish_raw([0, 1], [2, 0], world_id="")  # before any world: held, then judged
        assert statuses.wait(10.0, lambda s: "1 demonstrations held" in s.message) is not None
        assert statuses.last.rejected_total == 0
        inputs.publish_world()
        assert statuses.wait(10.0, lambda s: s.world_id == inputs.world_id
                             and s.rejected_total == 1) is not None
        assert "world mismatch" in statuses.last.last_rejection
        cases = {
            "state out of range": ([0, 64], [1, 1], 1.0, None),
            "negative state": ([-1, 0], [1, 1], 1.0, None),
            "action out of range": ([0, 1], [1, 5], 1.0, None),
            "length mismatch": ([0, 1, 2], [1, 1], 1.0, None),
            "empty": ([], [], 1.0, None),
            "NaN proficiency": ([0, 1], [2, 0], math.nan, None),
            "proficiency above 1": ([0, 1], [2, 0], 1.5, None),
            "proficiency below -1": ([0, 1], [2, 0], -1.01, None),
            "wrong world_id": ([0, 1], [2, 0], 1.0, "ow8c2s99-000000000000"),
            "empty world_id": ([0, 1], [2, 0], 1.0, ""),
        }
        for states, actions, proficiency, world_id in cases.values():
            inputs.publish_raw(states, actions, proficiency, world_id)
        total = 1 + len(cases)  # the held one with its empty world_id, then the cases
        status = statuses.wait(10.0, lambda s: s.rejected_total == total)
        assert status is not None, statuses.last
        assert status.demonstrations_total == 0
        reasons = learner.core.state().rejected
        assert reasons["world mismatch"] == 3
        assert reasons["bad proficiency"] == 3 and reasons["length mismatch"] == 1
        assert reasons["bad indices"] == 4  # two states, an action, the empty demonstration
        assert not any(reason.startswith("unusable") for reason in reasons)
        # ... and it still learns from good demonstrations afterwards
        inputs.publish_sampled(16, 1.0, seed=3)
        status = statuses.wait(30.0, lambda s: s.refits >= 1 and s.demonstrations_total == 16)
        assert status is not None, statuses.last
        assert status.rejected_total == total and status.message == "ok"
        reward = rewards.wait(5.0)
        assert reward is not None and np.all(np.isfinite(np.array(reward.data)))


# A scripted algorithm (registered per test): ok, then non-finite, then an exception, then slow.
SCRIPT: list[str] = []
CALLS: list[int] = []


def scripted_fit(mdp, features, counts, *, seed=0, init=None, **options) -> FitResult:
    action = SCRIPT[len(CALLS)] if len(CALLS) < len(SCRIPT) else "ok"
    CALLS.append(counts.total)
    if action == "raise":
        raise ValueError("scripted failure")
    if action == "slow":
        time.sleep(1.5)
    reward = np.full(mdp.n_states, np.nan) if action == "nan" else np.linspace(0, 1, mdp.n_states)
    return FitResult(reward=reward, algorithm="scripted", iterations=len(CALLS), objective=1.0)


def test_failed_fits_keep_the_last_good_reward_and_demos_count_during_a_fit(
    rclpy_context, monkeypatch: pytest.MonkeyPatch
):
    monkeypatch.setitem(ALGORITHMS, "scripted", (__name__, "scripted_fit"))
    SCRIPT[:] = ["ok", "nan", "raise", "slow", "slow"]
    CALLS.clear()
    world = ObjectWorld.generate(8, 2, 0)
    learner = _learner(rclpy_context, algorithm="scripted", refit_every_n=0, refit_period=0.0,
                       status_period=0.1)
    probe = rclpy.create_node("probe", context=rclpy_context)
    inputs = Inputs(probe, world)
    rewards = Collector(probe, RewardGrid, REWARD_TOPIC, qos.LATCHED)
    statuses = Collector(probe, LearnerStatus, STATUS_TOPIC, qos.STATUS)

    def refit() -> None:
        assert learner.wait_for_refit(learner.request_refit(), 10.0)

    with Spinner(rclpy_context, learner, probe, threads=2):
        inputs.publish_world()
        inputs.publish_sampled(4, 1.0, seed=0)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 4, 10.0)
        refit()  # ok
        assert rewards.wait(5.0) is not None
        inputs.publish_sampled(1, 1.0, seed=1)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 5, 10.0)
        refit()  # non-finite: dropped
        assert statuses.wait(5.0, lambda s: "non-finite" in s.message) is not None
        inputs.publish_sampled(1, 1.0, seed=2)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 6, 10.0)
        refit()  # raises: kept the last reward
        status = statuses.wait(5.0, lambda s: "scripted failure" in s.message)
        assert status is not None and status.refits == 1
        assert CALLS == [4, 5, 6]
        assert len(rewards) == 1  # only the good one ever went out
        assert rewards.messages[0].n_demonstrations == 4
        assert np.all(np.isfinite(np.array(rewards.messages[0].data)))
        assert np.all(np.isfinite(learner.core.state().reward))

        # A slow fit runs in the worker; demonstrations are counted meanwhile.
        inputs.publish_sampled(1, 1.0, seed=3)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 7, 10.0)
        ticket = learner.request_refit()
        assert wait_for(lambda: learner.fitting, 5.0)
        inputs.publish_sampled(10, 1.0, seed=4)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 17, 5.0)
        assert learner.fitting, "the fit should still be running"
        assert learner.wait_for_refit(ticket, 10.0)
        assert rewards.wait(5.0, lambda r: r.n_demonstrations == 7) is not None

        # Shutdown while a fit runs: the worker thread stops and nothing is left behind.
        inputs.publish_sampled(1, 1.0, seed=5)
        assert wait_for(lambda: learner.core.state().n_demonstrations == 18, 5.0)
        learner.request_refit()
        assert wait_for(lambda: learner.fitting, 5.0)
        assert len(CALLS) == 5
    workers = [t for t in threading.enumerate() if t.name == "learner-refit"]
    assert workers
    rclpy.try_shutdown(context=rclpy_context)  # destroys the learner: joins its worker
    assert not any(t.is_alive() for t in workers)


def test_world_policy_all_status_counts_every_kept_world(rclpy_context):
    """world_policy all: the status counts each kept world, and all their demonstrations."""
    worlds = [ObjectWorld.generate(8, 2, seed) for seed in (0, 1)]
    learner = _learner(rclpy_context, algorithm="maxent", options="", world_policy="all",
                       refit_every_n=0, refit_period=0.0)
    try:
        for n, world in enumerate(worlds, start=2):
            assert learner.core.set_world(world)
            for demo in sample_demonstrations(world.mdp, world.true_reward, n, 8, 1.0, rng=n):
                assert learner.core.add(demo.states, demo.actions, 1.0, world.world_id) is None
        status = learner.status()
        assert status.world_id == worlds[1].world_id and status.demonstrations_total == 5
        assert status.message.endswith(f"| 2 worlds: {worlds[0].world_id} 2, "
                                       f"{worlds[1].world_id} 3"), status.message
    finally:
        learner.destroy_node()


def test_a_flood_of_refused_input_builds_the_learner_state_once_per_log_line(rclpy_context,
                                                                             monkeypatch):
    """A refusal's log line (throttled) counts the refusals from core.state(): it is built for
    the lines logged, not for every refused message."""
    world = ObjectWorld.generate(8, 2, 0)
    learner = _learner(rclpy_context, algorithm="maxent", options="")
    try:
        assert learner.core.set_world(world)
        inner, built = learner.core.state, []
        monkeypatch.setattr(learner.core, "state", lambda: built.append(1) or inner())
        bad = convert.demonstration_to_msg([0, 1], [2, 0], 5.0, world.world_id, "probe", 0)
        for _ in range(200):
            learner._receive("demonstration", bad, "demonstration")
        assert inner().rejected == {"bad proficiency": 200}
        assert len(built) == 1, len(built)  # the one line logged within LOG_THROTTLE
    finally:
        learner.destroy_node()
