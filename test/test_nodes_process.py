"""Nodes as console scripts in their own processes, talking DDS to a test node in this one.

Each process runs .venv/bin/<script> with this test's ROS_DOMAIN_ID and localhost-only
discovery, and must exit 0 on SIGINT (Ctrl-C) or SIGTERM.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy", reason="needs the ROS 2 wheels (scripts/bootstrap.sh)")

from lirl_interfaces.msg import Demonstration as DemonstrationMsg  # noqa: E402
from lirl_interfaces.msg import LearnerStatus, RewardGrid  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from test_nodes_helpers import Collector, Spinner, wait_for  # noqa: E402

from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.topics import (  # noqa: E402
    DEMONSTRATIONS_TOPIC,
    REWARD_TOPIC,
    STATUS_TOPIC,
    WORLD_TOPIC,
)

BIN = Path(sys.prefix) / "bin"


def _start(script: str, ros_domain_id: int, *parameters: str) -> subprocess.Popen:
    exe = BIN / script
    if not exe.exists():
        pytest.fail(f"{exe} is not installed (scripts/bootstrap.sh)")
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    args = [str(exe)]
    if parameters:
        args += ["--ros-args"] + [item for p in parameters for item in ("-p", p)]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def _learner_probe(context) -> tuple:
    """A node that plays simulator and demonstrators to a learner process and hears its status."""
    probe = rclpy.create_node("probe", context=context)
    world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
    demo_pub = probe.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                                      qos.DEMONSTRATIONS_PUBLISHER)
    return probe, world_pub, demo_pub, Collector(probe, LearnerStatus, STATUS_TOPIC,
                                                 qos.STATUS)


def _stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0) -> tuple[int, str]:
    """Send `sig`, wait for the exit; kill (and fail) if it hangs. (returncode, output)."""
    try:
        if proc.poll() is None:
            proc.send_signal(sig)
        output, _ = proc.communicate(timeout=timeout)
        return proc.returncode, output
    except subprocess.TimeoutExpired:
        proc.kill()
        output, _ = proc.communicate()
        pytest.fail(f"process did not exit within {timeout} s of signal {sig}:\n{output}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_objectworld_sim_process_publishes_and_exits_cleanly_on_sigint(
    rclpy_context, ros_domain_id
):
    proc = _start("objectworld_sim", ros_domain_id, "size:=8", "seed:=6")
    try:
        probe = rclpy.create_node("probe", context=rclpy_context)
        worlds = Collector(probe, ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        client = AsyncParameterClient(probe, "objectworld_sim")
        with Spinner(rclpy_context, probe):
            msg = worlds.wait(20.0)
            assert msg is not None, "no world from the objectworld_sim process"
            assert msg.world_id == ObjectWorld.generate(8, 2, 6).world_id
            assert client.wait_for_services(10.0)
            future = client.set_parameters([Parameter("seed", value=7)])
            assert wait_for(future.done, 10.0) and future.result().results[0].successful
            second = worlds.wait(10.0, lambda m: m.seed == 7)
            assert second is not None
            assert second.world_id == ObjectWorld.generate(8, 2, 7).world_id
    finally:
        returncode, output = _stop(proc, signal.SIGINT)
    assert returncode == 0, output
    assert "Traceback" not in output, output


def test_learner_process_learns_from_this_process_and_exits_cleanly_on_sigint(
    rclpy_context, ros_domain_id
):
    world = ObjectWorld.generate(8, 2, 1)
    world_msg = convert.world_to_msg(world)
    proc = _start("learner", ros_domain_id, "refit_every_n:=8", "refit_period:=0.5",
                  "status_period:=0.2", "options:=scheme=single")
    try:
        probe, world_pub, demo_pub, statuses = _learner_probe(rclpy_context)
        rewards = Collector(probe, RewardGrid, REWARD_TOPIC, qos.LATCHED)
        world_pub.publish(world_msg)
        with Spinner(rclpy_context, probe):
            assert statuses.wait(20.0, lambda s: s.world_id == world_msg.world_id) is not None, (
                "the learner process never reported the world")
            demos = sample_demonstrations(world.mdp, world.true_reward, 16, 8, 1.0,
                                          np.random.default_rng(0))
            for i, demo in enumerate(demos):
                demo_pub.publish(convert.demonstration_to_msg(
                    demo.states, demo.actions, 1.0, world_msg.world_id, "probe", i))
            reward = rewards.wait(30.0, lambda r: r.n_demonstrations == 16)
            assert reward is not None, statuses.last
            assert np.all(np.isfinite(np.array(reward.data)))
            status = statuses.wait(5.0, lambda s: s.demonstrations_total == 16 and s.refits >= 1)
            assert status is not None and status.message == "ok"
            # More data, so that a fit is likely running when Ctrl-C arrives.
            for i, demo in enumerate(demos):
                demo_pub.publish(convert.demonstration_to_msg(
                    demo.states, demo.actions, 1.0, world_msg.world_id, "probe", 16 + i))
            assert statuses.wait(10.0, lambda s: s.demonstrations_total == 32) is not None
    finally:
        returncode, output = _stop(proc, signal.SIGINT)
    assert returncode == 0, output
    assert "Traceback" not in output, output


def test_demonstrator_process_streams_for_this_world_and_exits_cleanly_on_sigterm(
    rclpy_context, ros_domain_id
):
    world_msg = convert.world_to_msg(ObjectWorld.generate(8, 2, 3))
    proc = _start("inverted_demonstrator", ros_domain_id, "rate:=50.0")
    try:
        probe = rclpy.create_node("probe", context=rclpy_context)
        world_pub = probe.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        demos = Collector(probe, DemonstrationMsg, DEMONSTRATIONS_TOPIC,
                          qos.DEMONSTRATIONS_SUBSCRIBER)
        world_pub.publish(world_msg)
        with Spinner(rclpy_context, probe):
            received = demos.wait_count(10, 20.0)
            assert len(received) >= 10
            assert {m.world_id for m in received} == {world_msg.world_id}
            assert {m.proficiency for m in received} == {-1.0}
            assert {m.demonstrator_id for m in received} == {"inverted_demonstrator"}
    finally:
        returncode, output = _stop(proc, signal.SIGTERM)
    assert returncode == 0, output
    assert "Traceback" not in output, output


def test_learner_process_stops_a_long_fit_on_sigint_and_exits_0(rclpy_context, ros_domain_id):
    """A fit of many seconds (48x48, full restart scheme) must not delay Ctrl-C."""
    import time

    world = ObjectWorld.generate(48, 2, 4)
    proc = _start("learner", ros_domain_id, "refit_every_n:=200", "refit_period:=0.0",
                  "status_period:=0.1")
    try:
        probe, world_pub, demo_pub, statuses = _learner_probe(rclpy_context)
        with Spinner(rclpy_context, probe):
            world_pub.publish(convert.world_to_msg(world))
            assert statuses.wait(20.0, lambda s: s.world_id == world.world_id) is not None
            for i, demo in enumerate(sample_demonstrations(world.mdp, world.true_reward, 200, 8,
                                                           1.0, rng=5)):
                demo_pub.publish(convert.demonstration_to_msg(
                    demo.states, demo.actions, 1.0, world.world_id, "probe", i))
            assert statuses.wait(20.0, lambda s: s.message == "fitting"
                                 or s.demonstrations_total == 200) is not None
            time.sleep(0.5)  # the fit (seconds long) is under way
        sent = time.monotonic()
        returncode, output = _stop(proc, signal.SIGINT, timeout=15.0)
        assert time.monotonic() - sent < 8.0, output
    finally:
        if proc.poll() is None:
            _stop(proc, signal.SIGKILL)
    assert returncode == 0, output
    assert "Traceback" not in output and "still running" not in output, output


def test_a_callback_cut_short_by_shutdown_ends_the_spin_quietly(rclpy_context):
    """SIGTERM can shut the context down inside a callback, between two publishes: the rcl
    error (or invalid handle) of the second one is that shutdown, so the node exits 0. With the context still
    up, the same error is a real one and comes out."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from lirl_ros.nodes.runner import spin_until_shutdown

    node = rclpy.create_node("cut_short", context=rclpy_context)
    publisher = node.create_publisher(String, "cut_short", 1)
    published_after = []

    def tick() -> None:
        rclpy.shutdown(context=rclpy_context)  # what the signal handler does, mid-callback
        publisher.publish(String(data="after"))
        published_after.append(True)

    node.create_timer(0.01, tick)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin_until_shutdown(executor)  # returns, no error
    assert not published_after and not rclpy_context.ok()


def test_an_rcl_error_while_running_is_not_swallowed(ros_domain_id):
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    from lirl_ros.nodes.runner import spin_until_shutdown

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        node = rclpy.create_node("failing", context=context)

        def tick() -> None:
            raise _rclpy.RCLError("a real failure")

        node.create_timer(0.01, tick)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        with pytest.raises(_rclpy.RCLError, match="a real failure"):
            spin_until_shutdown(executor)
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")  # no half-made executor
def test_a_stop_signal_while_the_node_starts_exits_cleanly(ros_domain_id) -> None:
    """Ctrl-C between the node's construction and its executor (a slow start) shuts the
    context down first: the runner stops there with 0, not a traceback from the executor."""
    from rclpy.node import Node

    from lirl_ros.nodes.runner import run_node

    def starting() -> Node:
        node = Node("starting_node")
        rclpy.get_default_context().try_shutdown()  # as rclpy's SIGINT handler does
        return node

    assert run_node(starting, []) == 0
