"""map_sim and driver over real DDS (launch-free: nodes on an rclpy executor, own domain ids):
the published map world is the one receivers rebuild, drives become demonstrations on it,
a parameter change republishes, and two namespaced pipelines in one process never meet."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

import spinning  # noqa: E402
from lirl_interfaces.msg import PathDemonstration, RewardGrid  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Path  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from lirl_ros.core.engine.evd import evd  # noqa: E402
from lirl_ros.core.io.messages import path_from_msg, reward_from_msg  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.mapinput import MapAssembler, MapSpec, layer_to_grid, quantised  # noqa: E402
from lirl_ros.core.worlds.world import start_distribution  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.driver import Driver, pose_stamps_ns, pose_steps  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.map_sim import LAYER_TOPICS, MapSim  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    MAP_TOPIC,
    MAP_TRUE_REWARD_TOPIC,
    PATH_DEMONSTRATIONS_TOPIC,
)

SIDE = 16


def spin_until(executor, condition: Callable[[], bool], timeout: float = 20.0) -> bool:
    return spinning.spin_until(executor, condition, timeout)


class Listener:
    """Collects what a map consumer hears: map, layers, truth, drives (by topic)."""

    def __init__(self, context, namespace: str = "/") -> None:
        self.node = rclpy.create_node("listener", namespace=namespace, context=context)
        self.assembler = MapAssembler(MapSpec(LAYER_TOPICS))
        self.worlds: list = []
        self.truths: list = []
        self.paths: list[Path] = []
        self.path_demonstrations: list[PathDemonstration] = []
        self.node.create_subscription(OccupancyGrid, MAP_TOPIC,
                                      lambda m: self._assembled(self.assembler.map(m)),
                                      qos.LATCHED)
        for topic in LAYER_TOPICS:
            self.node.create_subscription(
                OccupancyGrid, topic,
                lambda m, t=topic: self._assembled(self.assembler.layer(t, m)), qos.LATCHED)
        self.node.create_subscription(RewardGrid, MAP_TRUE_REWARD_TOPIC,
                                      lambda m: self.truths.append(reward_from_msg(m)),
                                      qos.LATCHED)
        self.node.create_subscription(Path, "drives/good", self.paths.append,
                                      qos.DEMONSTRATIONS_SUBSCRIBER)
        self.node.create_subscription(PathDemonstration, PATH_DEMONSTRATIONS_TOPIC,
                                      self.path_demonstrations.append,
                                      qos.DEMONSTRATIONS_SUBSCRIBER)

    def _assembled(self, assembly) -> None:
        assert not assembly.problem, assembly.problem
        if assembly.world is not None:
            self.worlds.append(assembly.world)


def sim(context, side: int = SIDE, namespace: str = "/", **values) -> MapSim:
    overrides = [Parameter("width", value=side), Parameter("height", value=side),
                 *(Parameter(k, value=v) for k, v in values.items())]
    return MapSim(context=context, namespace=namespace, parameter_overrides=overrides)


def driver(context, name: str, proficiency: float, namespace: str = "/", mode: str = "path",
           **values) -> Driver:
    overrides = [Parameter("mode", value=mode),
                 *(Parameter(k, value=v) for k, v in values.items())]
    return Driver(name, proficiency, context=context, namespace=namespace,
                  cli_args=["--ros-args", "-r", "drives:=drives/good"],
                  parameter_overrides=overrides)


def test_pose_steps_recover_each_poses_step_and_stamps_increase():
    states = np.array([5, 6, 7, 8, 8, 8, 9, 5, 6])
    rng = np.random.default_rng(0)
    world = quantised(generate_map(SIDE, SIDE, seed=0))
    free = np.flatnonzero(~world.blocked)
    path = free[:1]  # a random walk on free cells
    for _ in range(60):
        x, y = path[-1] % SIDE, path[-1] // SIDE
        options = [c for c in (path[-1] + 1, path[-1] - 1, path[-1] + SIDE, path[-1] - SIDE)
                   if 0 <= c < SIDE * SIDE and abs(c % SIDE - x) + abs(c // SIDE - y) == 1
                   and not world.blocked[c]]
        path = np.append(path, rng.choice(options + [path[-1]]))
    from lirl_ros.core.worlds.mapworld import positions_to_cells
    for sequence in (states, path):
        poses = world.states_to_poses(sequence, rng)
        steps = pose_steps(sequence, positions_to_cells(world.geometry, poses[:, :2]))
        assert np.all(np.diff(steps) >= 0) and steps[0] == 0
        assert np.array_equal(sequence[steps], positions_to_cells(world.geometry, poses[:, :2]))
        stamps = pose_stamps_ns(steps, 10**9, 0.2)
        assert np.all(np.diff(stamps) > 0)
        assert stamps[-1] < 10**9 + len(sequence) * 200_000_000


def test_map_sim_publishes_the_world_receivers_rebuild(rclpy_context):
    node = sim(rclpy_context, kind="terrain", seed=3)
    listener = Listener(rclpy_context)
    executor = MultiThreadedExecutor(context=rclpy_context)
    for n in (node, listener.node):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: listener.worlds and listener.truths)
        expected = quantised(generate_map(SIDE, SIDE, seed=3, kind="terrain"))
        rebuilt, truth = listener.worlds[-1], listener.truths[-1]
        assert node.world_id == expected.world_id == rebuilt.world_id == truth.world_id
        np.testing.assert_array_equal(rebuilt.feature_matrix, expected.feature_matrix)
        np.testing.assert_array_equal(rebuilt.blocked, expected.blocked)
        np.testing.assert_allclose(truth.reward, expected.true_reward, rtol=1e-6, atol=1e-5)
        assert truth.source == "true"
        assert np.any(rebuilt.layers["roughness"] != np.round(rebuilt.layers["roughness"]))
        assert "roughness unknown" in rebuilt.feature_names  # terrain: an unsurveyed patch
        for name, values in expected.layers.items():  # layers at 1/100 steps, NaN as -1
            np.testing.assert_array_equal(layer_to_grid(rebuilt.layers[name]),
                                          layer_to_grid(values))
    finally:
        executor.shutdown()


def test_a_parameter_change_republishes_and_a_bad_one_is_refused(rclpy_context):
    node = sim(rclpy_context)
    listener = Listener(rclpy_context)
    executor = MultiThreadedExecutor(context=rclpy_context)
    for n in (node, listener.node):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: len(listener.truths) == 1 and listener.worlds)
        first = node.world_id
        refused = node.set_parameters([Parameter("kind", value="caves")])[0]
        assert not refused.successful and "kind must be one of" in refused.reason
        refused = node.set_parameters([Parameter("discount", value=1.0)])[0]
        assert not refused.successful and "below 1" in refused.reason
        refused = node.set_parameters([Parameter("width", value=4)])[0]
        assert not refused.successful
        assert node.worlds_published == 1 and node.world_id == first
        assert node.set_parameters([Parameter("seed", value=9)])[0].successful
        assert node.world_id != first
        assert spin_until(executor, lambda: len(listener.truths) == 2
                          and listener.worlds[-1].world_id == node.world_id)
        assert listener.truths[-1].world_id == node.world_id
        expected = quantised(generate_map(SIDE, SIDE, seed=9))
        assert node.world_id == expected.world_id
        # another geometry: the map comes first, then layers of its size
        assert node.set_parameters([Parameter("width", value=20)])[0].successful
        assert spin_until(executor, lambda: listener.worlds[-1].world_id == node.world_id)
        assert listener.worlds[-1].geometry.width == 20
    finally:
        executor.shutdown()


def test_drives_become_demonstrations_on_the_map_with_few_cuts(rclpy_context):
    node = sim(rclpy_context, seed=2)
    good = driver(rclpy_context, "good_driver", 1.0, rate=200.0, count=30, seed=1)
    bad = driver(rclpy_context, "bad_driver", -1.0, mode="path_demonstration", rate=200.0,
                 count=10, seed=2, id="bad")
    listener = Listener(rclpy_context)
    executor = MultiThreadedExecutor(context=rclpy_context)
    for n in (node, good, bad, listener.node):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: len(listener.paths) == 30
                          and len(listener.path_demonstrations) == 10)
        world = listener.worlds[-1]
        assert good.world_id == bad.world_id == world.world_id == node.world_id
        pieces, cuts = 0, {}
        for msg in listener.paths:
            received = path_from_msg(msg)
            assert received.frame_id == "map"
            assert np.all(np.diff(received.stamps_ns) > 0)  # stamped along the drive
            span = (received.stamps_ns[-1] - received.stamps_ns[0]) / 1e9
            assert 0.0 < span < 40 * 0.2
            conversion = world.path_to_demonstrations(received.xy)
            pieces += len(conversion.demonstrations)
            for reason, n in conversion.cuts.items():
                cuts[reason] = cuts.get(reason, 0) + n
        assert pieces >= 30 and sum(cuts.values()) <= 3, cuts
        sequences = [int(m.sequence) for m in listener.path_demonstrations]
        assert sequences == list(range(10))
        assert {m.demonstrator_id for m in listener.path_demonstrations} == {"bad"}
        assert {m.proficiency for m in listener.path_demonstrations} == {-1.0}
        # poses lie off the cell centres (sub-cell noise) and carry a heading
        xy = path_from_msg(listener.paths[0]).xy / world.geometry.resolution
        assert np.any(np.abs(xy - np.floor(xy) - 0.5) > 0.05)
        assert any(abs(p.pose.orientation.z) > 0.1 for p in listener.paths[0].poses)
        # the good driver finds the high-reward cells, the bad one the low ones
        good_cells = np.concatenate([world.path_to_demonstrations(path_from_msg(m).xy)
                                     .demonstrations[0][0] for m in listener.paths])
        bad_cells = np.concatenate([world.path_to_demonstrations(path_from_msg(m.path).xy)
                                    .demonstrations[0][0] for m in listener.path_demonstrations])
        truth = node.world.true_reward
        assert truth[good_cells].mean() > truth[bad_cells].mean() + 2.0
        assert good.finished and bad.finished
        # a new map restarts the sequence
        assert node.set_parameters([Parameter("seed", value=5)])[0].successful
        assert spin_until(executor, lambda: good.world_id == node.world_id
                          and len(listener.path_demonstrations) == 20, timeout=60.0)
        assert [int(m.sequence) for m in listener.path_demonstrations[10:]] == list(range(10))
        assert good.maps == 2
    finally:
        executor.shutdown()


def pipeline(context, namespace: str, seed: int) -> tuple[MapSim, Driver, Driver, Learner]:
    return (
        sim(context, namespace=namespace, seed=seed),
        driver(context, "good_driver", 1.0, namespace=namespace, rate=100.0, count=24,
               seed=seed + 1),
        driver(context, "bad_driver", -1.0, namespace=namespace, mode="path_demonstration",
               rate=100.0, count=8, seed=seed + 2),
        Learner(context=context, namespace=namespace, parameter_overrides=[
            Parameter("world_source", value="map"),
            Parameter("feature_topics", value=list(LAYER_TOPICS)),
            Parameter("path_topics", value=["drives/good"]),
            Parameter("path_proficiencies", value=[1.0]),
            Parameter("options", value="scheme=single"),
            Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0)]),
    )


def test_two_namespaced_map_pipelines_learn_separately(rclpy_context):
    robots = {"/robot1": pipeline(rclpy_context, "/robot1", 11),
              "/robot2": pipeline(rclpy_context, "/robot2", 22)}
    executor = MultiThreadedExecutor(context=rclpy_context)
    for nodes in robots.values():
        for n in nodes:
            executor.add_node(n)
    try:
        assert spin_until(executor, lambda: all(
            nodes[3].core.state().n_demonstrations + nodes[3].core.state().rejected_total >= 32
            for nodes in robots.values()), timeout=40.0)
        time.sleep(0.3)
        for _ in range(20):  # anything stray would arrive now
            executor.spin_once(timeout_sec=0.02)
        ids = {ns: nodes[0].world_id for ns, nodes in robots.items()}
        assert ids["/robot1"] != ids["/robot2"]
        for ns, (_, good, bad, learner) in robots.items():
            state = learner.core.state()
            assert state.world_id == ids[ns] and good.world_id == bad.world_id == ids[ns]
            assert state.true_reward_given and state.rejected_total == 0
            assert state.n_demonstrations == 32, (ns, state.n_demonstrations)  # none from the other
            assert dict(zip(state.proficiencies, state.counts)) == {1.0: 24, -1.0: 8}
            assert learner.resolve_topic_name(MAP_TOPIC) == f"{ns}/map"
        for ns, (map_sim, _, _, learner) in robots.items():
            ticket = learner.request_refit()
            assert spin_until(executor, lambda learner=learner, ticket=ticket:
                              learner.wait_for_refit(ticket, 0.01), 120.0)
            report = learner.last_report
            assert report is not None and report.ok, report
            world = map_sim.world
            zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states),
                       start=start_distribution(world))
            assert report.evd < 0.5 * zero, (ns, report.evd, zero)
    finally:
        executor.shutdown()
