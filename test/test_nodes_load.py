"""Load: 10,000 demonstrations published as fast as possible from another process all reach
the learner, and its memory stays flat.

The publisher runs in a subprocess (this file, run as a script) on purpose: within one process
Fast DDS delivers intra-process, and a KEEP_ALL reader that falls behind then loses samples
instead of pushing back (measured: ~6,000 of 10,000 arrive); across processes reliable
KEEP_ALL on both sides throttles the writer and nothing is lost.

Memory is the Python heap the learner owns (DDS buffers are C++ and not counted), measured
two ways that cost nothing or little: the number of live Python allocator blocks
(sys.getallocatedblocks) may grow by at most 4,000 between 2,000 and 10,000 demonstrations
(half a block a demonstration), and of what tracemalloc sees allocated during the last 3,000,
at most 256 KiB (87 bytes a demonstration) may still be alive. Keeping anything per
demonstration -- its message, or just its two small int64 arrays (>= 2 blocks, ~350 bytes) --
breaks both bounds several times over (16,000 blocks; 1 MiB), while the learner's counts are a
fixed (levels x S x A) array. The slack is rclpy's own: a plain counting subscriber shows
20-60 KiB and 600-1,400 blocks alive from its take path, not growing with the count.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

TOTAL = 10_000
WARMUP = 2_000
TRACED_FROM = 7_000
#: Python allocator blocks alive may grow by at most this between WARMUP and TOTAL.
BLOCK_BOUND = 4_000
#: Bytes allocated (traced) during the last TOTAL - TRACED_FROM and still alive at the end.
TRACED_BOUND = 256 * 1024


def publish(count: int, size: int, seed: int, timeout: float) -> int:
    """The publisher process: world, then `count` demonstrations as fast as possible."""
    import rclpy
    from lirl_interfaces.msg import Demonstration as DemonstrationMsg
    from lirl_interfaces.msg import LearnerStatus
    from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from lirl_ros.core import ObjectWorld, sample_demonstrations
    from lirl_ros.nodes import convert, qos
    from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, STATUS_TOPIC, WORLD_TOPIC

    world = ObjectWorld.generate(size, 2, seed)
    world_msg = convert.world_to_msg(world)
    pool = sample_demonstrations(world.mdp, world.true_reward, 256, 8, 1.0,
                                 np.random.default_rng(seed))
    msgs = [convert.demonstration_to_msg(d.states, d.actions, 1.0, world_msg.world_id, "flood", 0)
            for d in pool]
    flood = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    with rclpy.init():
        node = rclpy.create_node("flood")
        latest: list = []
        node.create_subscription(LearnerStatus, STATUS_TOPIC, latest.append, qos.STATUS)
        world_pub = node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        demo_pub = node.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC, flood)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        world_pub.publish(world_msg)
        deadline = time.monotonic() + timeout

        def learner_has(total: int) -> bool:
            return bool(latest) and latest[-1].world_id == world_msg.world_id and (
                latest[-1].demonstrations_total >= total)

        while not learner_has(0) or demo_pub.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                print(json.dumps({"error": "the learner never reported the world"}), flush=True)
                return 1
        started = time.perf_counter()
        for i in range(count):
            msg = msgs[i % len(msgs)]
            msg.sequence = i
            demo_pub.publish(msg)
        seconds = time.perf_counter() - started
        print(json.dumps({"published": count, "publish_seconds": seconds}), flush=True)
        # Stay until everything is acknowledged: reliable re-sends need the writer alive.
        while not learner_has(count) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return 0 if learner_has(count) else 1


def start_publisher(count: int, size: int, seed: int, timeout: float) -> subprocess.Popen:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--count", str(count), "--size",
         str(size), "--seed", str(seed), "--timeout", str(timeout)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def test_ten_thousand_demonstrations_are_all_counted_and_memory_stays_flat(rclpy_context):
    from rclpy.parameter import Parameter
    from test_nodes_helpers import Spinner, wait_for

    from lirl_ros.nodes.learner import Learner

    learner = Learner(context=rclpy_context, parameter_overrides=[
        Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0),
        Parameter("status_period", value=0.2)])
    proc = start_publisher(TOTAL, 8, 0, 130.0)  # outlasts the three 40 s waits below

    def received(n: int, timeout: float) -> None:
        assert wait_for(lambda: learner.core.state().n_demonstrations >= n, timeout, 0.005), (
            learner.core.state().n_demonstrations)

    try:
        with Spinner(rclpy_context, learner):
            received(WARMUP, 40.0)
            blocks = sys.getallocatedblocks()
            started = time.perf_counter()
            received(TRACED_FROM, 40.0)
            tracemalloc.start()  # costs ~3x per message: only for the last stretch
            received(TOTAL, 40.0)
            traced = tracemalloc.get_traced_memory()[0]
            tracemalloc.stop()
            ingest = time.perf_counter() - started
            block_growth = sys.getallocatedblocks() - blocks
            out, err = proc.communicate(timeout=20.0)
    finally:
        if tracemalloc.is_tracing():
            tracemalloc.stop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, (out, err)
    state = learner.core.state()
    assert state.n_demonstrations == TOTAL  # none lost, none twice
    assert state.rejected_total == 0
    assert dict(zip(state.proficiencies, state.counts)) == {1.0: TOTAL}
    print(f"ingest {(TOTAL - WARMUP) / ingest:.0f} demos/s; {block_growth} more Python blocks "
          f"after {TOTAL - WARMUP} demonstrations, {traced / 1024:.1f} KiB retained of the "
          f"last {TOTAL - TRACED_FROM}; publisher: {out.strip()}")
    assert block_growth < BLOCK_BOUND, f"{block_growth} Python memory blocks more"
    assert traced < TRACED_BOUND, f"{traced} bytes retained"


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="publisher half of the learner load test")
    parser.add_argument("--count", type=int, default=TOTAL)
    parser.add_argument("--size", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=50.0)
    ns = parser.parse_args()
    sys.exit(publish(ns.count, ns.size, ns.seed, ns.timeout))
