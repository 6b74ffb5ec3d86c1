"""A robot's own log into the live learner over real DDS (launch-free, own domain ids): a
namespaced robot-log driver's odometry reaches the map frame through tf and becomes drives, the
reward map comes back in the map's geometry from coarser learning cells, pose topics of the
wrong type (or of two) are refused and counted while the node stays up, and shutdown hands the
drive under way over."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

import spinning  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from lirl_interfaces.msg import RewardGrid  # noqa: E402
from nav_msgs.msg import OccupancyGrid, Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import MultiThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from lirl_ros.core.algorithms.transfer import reward_on_map  # noqa: E402
from lirl_ros.core.worlds.mapio import learned_costmap  # noqa: E402
from lirl_ros.nodes import qos  # noqa: E402
from lirl_ros.nodes.driver import Driver  # noqa: E402
from lirl_ros.nodes.learner import Learner  # noqa: E402
from lirl_ros.nodes.map_sim import LAYER_TOPICS, MapSim  # noqa: E402

SIDE = 16


def spin_until(executor, condition: Callable[[], bool], timeout: float = 20.0) -> bool:
    return spinning.spin_until(executor, condition, timeout)


def map_sim(context, namespace: str = "/", **values) -> MapSim:
    return MapSim(context=context, namespace=namespace, parameter_overrides=[
        Parameter("width", value=SIDE), Parameter("height", value=SIDE),
        Parameter("kind", value="terrain"), *(Parameter(k, value=v) for k, v in values.items())])


def learner(context, namespace: str = "/", **values) -> Learner:
    given = {"world_source": "map", "feature_topics": list(LAYER_TOPICS),
             "options": "scheme=single", "refit_every_n": 0, "refit_period": 0.0, **values}
    return Learner(context=context, namespace=namespace,
                   parameter_overrides=[Parameter(k, value=v) for k, v in given.items()])


def cut_drives(node: Learner) -> int:
    return sum(n for reason, n in node.core.state().robot_log.items()
               if reason.startswith("cut: ") and reason != "cut: no motion")


def test_a_namespaced_robot_log_is_learned_through_tf_and_the_reward_map_is_the_maps(
        rclpy_context):
    ns = "/robot1"
    sim = map_sim(rclpy_context, ns, seed=4)
    robot = Driver("good_driver", 1.0, context=rclpy_context, namespace=ns,
                   parameter_overrides=[
                       Parameter("mode", value="robot_log"), Parameter("rate", value=50.0),
                       Parameter("speed", value=2.0), Parameter("wait", value=1.2),
                       Parameter("count", value=4), Parameter("seed", value=3),
                       Parameter("frame_prefix", value="robot1/")])
    node = learner(rclpy_context, ns, pose_topics=["odom"], pose_proficiencies=[1.0],
                   cell_size=0.2)
    listener = rclpy.create_node("listener", namespace=ns, context=rclpy_context)
    heard: dict[str, list] = {"reward_map": [], "reward": [], "odom": [], "costmap": []}
    listener.create_subscription(OccupancyGrid, "lirl/reward_map", heard["reward_map"].append,
                                 qos.LATCHED)
    listener.create_subscription(OccupancyGrid, "lirl/costmap", heard["costmap"].append,
                                 qos.LATCHED)
    listener.create_subscription(RewardGrid, "lirl/reward", heard["reward"].append, qos.LATCHED)
    listener.create_subscription(Odometry, "odom", heard["odom"].append, qos.POSE_SUBSCRIBER)
    executor = MultiThreadedExecutor(context=rclpy_context)
    for n in (sim, robot, node, listener):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: robot.finished and cut_drives(node) >= 4, 40.0), (
            robot.published, node.core.state().robot_log)
        state = node.core.state()
        assert state.n_demonstrations >= 3, state.robot_log
        # every drive ends where the robot waits at its goal: cut there by the stop or by the
        # next goal, whichever the learner saw first (a loaded machine delays the stop)
        ends = state.robot_log.get("cut: stop", 0) + state.robot_log.get("cut: goal", 0)
        assert ends >= 3, state.robot_log
        # the poses were in the robot's own odom frame: only tf took them into the map's
        assert heard["odom"] and {m.header.frame_id for m in heard["odom"]} == {"robot1/odom"}
        assert {m.child_frame_id for m in heard["odom"]} == {"robot1/base_footprint"}
        graph = dict(listener.get_topic_names_and_types())
        assert "/robot1/tf" in graph and "/robot1/tf_static" in graph and "/tf" not in graph
        ticket = node.request_refit()
        assert spin_until(executor, lambda: node.wait_for_refit(ticket, 0.01) and
                          heard["reward_map"] and heard["reward"] and heard["costmap"], 120.0)
        assert node.last_report is not None and node.last_report.ok, node.last_report
        fit = node.core.state().last_fit
        check_reward_map(heard["reward_map"][-1], heard["reward"][-1], sim, state.world, fit)
        check_costmap(heard["costmap"][-1], sim, state.world, fit)
    finally:
        executor.shutdown()


def check_reward_map(grid: OccupancyGrid, reward: RewardGrid, sim: MapSim, world,
                     fit) -> None:
    """The reward map has the input map's geometry; each map cell shows the model's reward at
    that cell's own features, the map's blocked cells -1, and reward stays on the learning
    grid."""
    fine = sim.world.geometry
    assert (grid.info.width, grid.info.height) == (fine.width, fine.height) == (SIDE, SIDE)
    assert grid.info.resolution == pytest.approx(fine.resolution)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == fine.origin[:2]
    assert (reward.width, reward.height) == (SIDE // 2, SIDE // 2) == (
        world.geometry.width, world.geometry.height)
    learned = np.asarray(reward.data, dtype=np.float64)
    np.testing.assert_allclose(fit.reward, learned)  # the published reward is this fit's
    values = np.asarray(grid.data, dtype=np.int64).reshape(SIDE, SIDE)
    map_blocked = sim.world.blocked.reshape(SIDE, SIDE)
    assert np.all(values[map_blocked] == -1)
    expected = reward_on_map(world, learned, fit)
    assert expected.how == "predicted"
    on_map = expected.reward.reshape(SIDE, SIDE)
    scaled = np.clip(np.rint(99.0 * (on_map + 10.0) / 15.0), 0, 99)  # reward_map_range
    np.testing.assert_array_equal(values[~map_blocked], scaled[~map_blocked])
    # the map's resolution shows: within some learning cell (2 x 2 map cells) rewards differ
    blocks = on_map.reshape(SIDE // 2, 2, SIDE // 2, 2).transpose(0, 2, 1, 3).reshape(-1, 4)
    free = ~map_blocked.reshape(SIDE // 2, 2, SIDE // 2, 2).transpose(0, 2, 1, 3).reshape(-1, 4)
    assert any(np.ptp(b[f]) > 0 for b, f in zip(blocks, free) if f.all())


def check_costmap(grid: OccupancyGrid, sim: MapSim, world, fit) -> None:
    """lirl/costmap is what `lirl export` writes for this fit: the map's geometry and frame,
    0..99 on free cells with free space from the fit's free_reward, the map's walls 100."""
    fine = sim.world.geometry
    assert (grid.info.width, grid.info.height) == (fine.width, fine.height)
    assert grid.info.resolution == pytest.approx(fine.resolution)
    assert grid.header.frame_id == "map"
    values = np.asarray(grid.data, dtype=np.int16)
    on_map = reward_on_map(world, fit.reward, fit)
    expected = learned_costmap(fit.reward, world, on_map.reward, fit.free_reward)
    np.testing.assert_array_equal(values, expected.values)
    assert np.all(values[sim.world.blocked] == 100) and values[~sim.world.blocked].max() <= 99
    assert fit.free_reward is not None and np.any(values[~sim.world.blocked] == 0)


def test_pose_topics_of_a_wrong_type_or_of_two_are_refused_counted_and_the_node_stays_up(
        rclpy_context, ros_domain_id):
    talker = rclpy.create_node("talker", context=rclpy_context)
    talker.create_publisher(String, "weird", 10)
    talker.create_publisher(PoseStamped, "mixed", 10)
    # a second type on one topic needs another participant (DDS refuses it in one)
    other = Context()
    rclpy.init(context=other, domain_id=ros_domain_id)
    stranger = rclpy.create_node("stranger", context=other)
    odometry = stranger.create_publisher(Odometry, "mixed", 10)
    executor = MultiThreadedExecutor(context=rclpy_context)
    executor.add_node(talker)
    try:
        assert spin_until(executor, lambda: len(dict(
            talker.get_topic_names_and_types()).get("/mixed", [])) == 2)
        node = learner(rclpy_context, pose_topics=["weird", "mixed"],
                       pose_proficiencies=[1.0, -1.0])
        executor.add_node(node)
        for _ in range(60):  # three seconds: several looks at the graph
            executor.spin_once(timeout_sec=0.05)
        records = node.core.state().robot_log
        assert records == {  # each once, however often the node looked
            "not a pose type: std_msgs/msg/String": 1,
            "type conflict: /mixed has geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry": 1,
        }, records
        assert node.status().message == "waiting for a world"  # up and answering
        # one of the two publishers goes: the topic has one pose type now, and is followed
        stranger.destroy_publisher(odometry)
        assert spin_until(executor, lambda: "/mixed" not in node._pose_waiting, 20.0)
        assert list(node._pose_waiting) == ["/weird"]  # still refused, not counted again
        assert node.core.state().robot_log["not a pose type: std_msgs/msg/String"] == 1
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=other)


def test_shutdown_hands_the_drive_under_way_over(rclpy_context):
    sim = map_sim(rclpy_context, seed=2)
    node = learner(rclpy_context, pose_topics=["robot/pose"], pose_proficiencies=[1.0],
                   goal_topic="")
    talker = rclpy.create_node("talker", context=rclpy_context)
    publisher = talker.create_publisher(PoseStamped, "robot/pose", qos.ROBOT_STREAM)
    executor = MultiThreadedExecutor(context=rclpy_context)
    for n in (sim, node, talker):
        executor.add_node(n)
    try:
        assert spin_until(executor, lambda: node.core.state().world is not None
                          and "/robot/pose" not in node._pose_waiting
                          and publisher.get_subscription_count() == 1)
        world = sim.world
        free = ~world.blocked.reshape(SIDE, SIDE)
        row = next(y for y in range(SIDE) if free[y, 2:10].all())
        for i in range(40):  # moving along a free row, never stopping: a drive under way
            msg = PoseStamped()
            msg.header.frame_id = "map"
            msg.header.stamp.sec, msg.header.stamp.nanosec = 100, i * 20_000_000
            msg.pose.position.x = (2.5 + 7.0 * i / 39) * world.geometry.resolution
            msg.pose.position.y = (row + 0.5) * world.geometry.resolution
            msg.pose.orientation.w = 1.0
            publisher.publish(msg)
        # best effort on loopback: wait until (nearly) all of them were read, however loaded
        assert spin_until(executor, lambda: node.core.state().robot_log.get("poses read", 0)
                          >= 30, 20.0), node.core.state().robot_log
        for _ in range(10):
            executor.spin_once(timeout_sec=0.05)
        state = node.core.state()
        assert state.n_demonstrations == 0 and cut_drives(node) == 0, state.robot_log
        executor.remove_node(node)
        node.destroy_node()
        state = node.core.state()
        assert state.robot_log.get("cut: end of log") == 1, state.robot_log
        assert state.n_demonstrations == 1 and state.rejected_total == 0
    finally:
        executor.shutdown()
