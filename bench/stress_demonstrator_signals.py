"""Stress: runtime parameter changes on a streaming demonstrator process, then SIGINT.

One run once saw a SIGSEGV (-11) of expert_demonstrator on SIGINT after runtime parameter
changes. This starts the console script, publishes a world, hammers it with parameter sets
(rate, seed, proficiency, length) from another node while it streams, sends SIGINT at a random
moment and records the exit status; repeated --runs times. Prints the exit statuses seen.

    .venv/bin/python bench/stress_demonstrator_signals.py --runs 30
"""

from __future__ import annotations

import argparse
import collections
import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import rclpy  # noqa: E402
from lirl_interfaces.msg import ObjectWorld as ObjectWorldMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from lirl_ros.core import ObjectWorld  # noqa: E402
from lirl_ros.nodes import convert, qos  # noqa: E402
from lirl_ros.nodes.topics import WORLD_TOPIC  # noqa: E402


def one_run(domain: int, rng: random.Random) -> tuple[int, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    exe = Path(sys.prefix) / "bin" / "expert_demonstrator"
    proc = subprocess.Popen([str(exe), "--ros-args", "-p", "rate:=500.0"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node("stress", context=context)
        pub = node.create_publisher(ObjectWorldMsg, WORLD_TOPIC, qos.LATCHED)
        pub.publish(convert.world_to_msg(ObjectWorld.generate(12, 2, rng.randrange(100))))
        client = AsyncParameterClient(node, "expert_demonstrator")
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()
        client.wait_for_services(timeout_sec=10.0)
        deadline = time.monotonic() + rng.uniform(0.5, 3.0)
        while time.monotonic() < deadline:
            client.set_parameters([
                Parameter("rate", value=rng.choice([5.0, 50.0, 500.0, 2000.0])),
                Parameter("seed", value=rng.randrange(1000)),
                Parameter("proficiency", value=rng.uniform(-1, 1)),
                Parameter("length", value=rng.choice([1, 8, 40])),
            ])
            time.sleep(rng.uniform(0.0, 0.05))
        proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
            return -999, output
        executor.shutdown()
        return proc.returncode, output
    finally:
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.kill()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--domain", type=int, default=151)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    statuses: collections.Counter[int] = collections.Counter()
    for i in range(args.runs):
        code, output = one_run(args.domain, rng)
        statuses[code] += 1
        if code != 0:
            print(f"run {i}: exit {code}\n{output[-2000:]}", flush=True)
        print(f"[{i + 1}/{args.runs}] exit statuses so far: {dict(statuses)}", file=sys.stderr)
    print(f"exit statuses over {args.runs} runs: {dict(statuses)}")
    return 0 if set(statuses) == {0} else 1


if __name__ == "__main__":
    sys.exit(main())
