"""Learner ingest rate: demonstrations a second the learner node takes in over DDS.

Not a test: prints the rates measured in this run. A publisher process (this script with
--publisher) sends --n demonstrations as fast as it can (RELIABLE, KEEP_ALL, so nothing is
lost); the learner node runs here with refits off and counts them. Also printed: the same
demonstrations through OnlineLearner.add alone (no ROS), which bounds what the node can do.
--paths instead times MapWorld.path_to_demonstrations on about 10^5 simulated poses of a
40 x 40 terrain map (the drive converter every nav_msgs/Path goes through; no ROS).
Usage:
    python bench/bench_ingest.py [--n 10000] [--size 8] [--domain-id N] [--paths]
Discovery stays on localhost (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST is forced).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.core.online.learner import OnlineLearner  # noqa: E402
from lirl_ros.nodes import convert  # noqa: E402


def _pool(size: int, seed: int) -> tuple[ObjectWorld, list]:
    world = ObjectWorld.generate(size, 2, seed)
    return world, sample_demonstrations(world.mdp, world.true_reward, 512, 8, 1.0,
                                        np.random.default_rng(seed))


def publisher(n: int, size: int, seed: int, domain_id: int, timeout: float) -> int:
    """Publish the world, wait for the learner to have it, flood n demonstrations, linger."""
    import rclpy
    from lirl_interfaces.msg import Demonstration as DemonstrationMsg
    from lirl_interfaces.msg import LearnerStatus
    from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from lirl_ros.nodes import qos
    from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC, STATUS_TOPIC, WORLD_TOPIC

    world, pool = _pool(size, seed)
    world_msg = convert.world_to_msg(world)
    msgs = [convert.demonstration_to_msg(d.states, d.actions, 1.0, world_msg.world_id, "bench", 0)
            for d in pool]
    flood = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    with rclpy.init(domain_id=domain_id):
        node = rclpy.create_node("bench_flood")
        latest: list = []
        node.create_subscription(LearnerStatus, STATUS_TOPIC, latest.append, qos.STATUS)
        node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED).publish(world_msg)
        demo_pub = node.create_publisher(DemonstrationMsg, DEMONSTRATIONS_TOPIC, flood)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        deadline = time.monotonic() + timeout

        def learner_has(total: int) -> bool:
            return bool(latest) and latest[-1].world_id == world_msg.world_id and (
                latest[-1].demonstrations_total >= total)

        while not learner_has(0) or demo_pub.get_subscription_count() == 0:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                return 1
        started = time.perf_counter()
        for i in range(n):
            msg = msgs[i % len(msgs)]
            msg.sequence = i
            demo_pub.publish(msg)
        print(json.dumps({"publish_seconds": time.perf_counter() - started}), flush=True)
        while not learner_has(n) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    return 0


def core_rate(n: int, size: int, seed: int) -> float:
    """OnlineLearner.add alone, from messages (the node's per-demonstration work)."""
    world, pool = _pool(size, seed)
    msgs = [convert.demonstration_to_msg(d.states, d.actions, 1.0, world.world_id, "bench", 0)
            for d in pool]
    learner = OnlineLearner()
    learner.set_world(world)
    started = time.perf_counter()
    for i in range(n):
        learner.receive("demonstration", msgs[i % len(msgs)])
    return n / (time.perf_counter() - started)


def node_rate(n: int, size: int, seed: int, domain_id: int, timeout: float) -> dict:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from lirl_ros.nodes.learner import Learner
    from lirl_ros.nodes.runner import spin_until_shutdown

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    proc = None
    try:
        learner = Learner(context=context, parameter_overrides=[
            Parameter("refit_every_n", value=0), Parameter("refit_period", value=0.0),
            Parameter("status_period", value=0.2)])
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(learner)
        spinner = threading.Thread(target=spin_until_shutdown, args=(executor,), daemon=True)
        spinner.start()
        proc = subprocess.Popen(
            [sys.executable, __file__, "--publisher", "--n", str(n), "--size", str(size),
             "--seed", str(seed), "--domain-id", str(domain_id), "--timeout", str(timeout)],
            stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + timeout
        while learner.core.state().n_demonstrations == 0 and time.monotonic() < deadline:
            time.sleep(0.001)
        first = time.perf_counter()
        while learner.core.state().n_demonstrations < n and time.monotonic() < deadline:
            time.sleep(0.001)
        seconds = time.perf_counter() - first
        received = learner.core.state().n_demonstrations
        out, _ = proc.communicate(timeout=30)
        executor.shutdown()
        spinner.join(5.0)
        learner.destroy_node()
        published = json.loads(out.strip().splitlines()[-1]) if out.strip() else {}
        return {"received": received, "seconds": seconds,
                "rate": (received - 1) / seconds if seconds > 0 else float("nan"),
                "publish_seconds": published.get("publish_seconds", float("nan"))}
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        rclpy.try_shutdown(context=context)


def path_rate(repeats: int = 5) -> None:
    """Poses a second through MapWorld.path_to_demonstrations (median of `repeats` runs)."""
    from lirl_ros.core.worlds.mapgen import generate_map
    from lirl_ros.core.worlds.world import start_distribution

    world = generate_map(40, 40, 3, "terrain")
    rng = np.random.default_rng(0)
    demos = sample_demonstrations(world.mdp, world.true_reward, 400, 250, 1.0, rng,
                                  start=start_distribution(world))
    poses = world.states_to_poses(np.concatenate([d.states for d in demos]), rng)
    seconds = []
    for _ in range(repeats):
        started = time.perf_counter()
        world.path_to_demonstrations(poses, min_steps=1)
        seconds.append(time.perf_counter() - started)
    median = float(np.median(seconds))
    print(f"path_to_demonstrations, {len(poses):,} poses of a 40x40 terrain map: "
          f"{median:.2f} s median of {repeats} ({len(poses) / median:,.0f} poses/s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--size", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--domain-id", type=int,
                        default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0))
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--paths", action="store_true", help="time the Path converter only")
    args = parser.parse_args()
    if args.paths:
        path_rate()
        return 0
    if args.publisher:
        return publisher(args.n, args.size, args.seed, args.domain_id, args.timeout)

    print(f"learner ingest, {args.n} demonstrations of 8 steps, {args.size}x{args.size} world, "
          f"ROS domain {args.domain_id} (localhost only)")
    print(f"  OnlineLearner.add alone      {core_rate(args.n, args.size, args.seed):>10,.0f} demos/s")
    result = node_rate(args.n, args.size, args.seed, args.domain_id, args.timeout)
    print(f"  publisher (KEEP_ALL) wrote   {args.n / result['publish_seconds']:>10,.0f} demos/s"
          f"  ({result['publish_seconds']:.2f} s)")
    print(f"  learner node over DDS        {result['rate']:>10,.0f} demos/s"
          f"  ({result['received']}/{args.n} received in {result['seconds']:.2f} s)")
    return 0 if result["received"] == args.n else 1


if __name__ == "__main__":
    sys.exit(main())
