"""Replay and recording speed: what the bag tools cost next to the learner.

Not a test: prints what this run measured. Two parts:

* offline: a bag of N 8-step demonstrations on a 32x32 objectworld replayed into the learner
  core with refits off (read + decode + validate + aggregate), next to reading and decoding
  alone, so the core's share is visible.
* recording: a publisher paced at --rate demonstrations per second for --seconds, a counting
  subscriber with the learner's QoS (KEEP_ALL), once without and once with a recorder, in one
  process on one executor as `lirl session --record` runs it, and once with the recorder as a
  separate process (the `recorder` console script). Reported: the publish rate achieved, what
  the subscriber received, and what the recorder wrote.

Usage: python bench/bench_replay.py [--n 10000] [--rate 1000] [--seconds 5] [--skip-dds]
DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on ROS_DOMAIN_ID (default 42).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", "42")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from lirl_ros.bags import DEMONSTRATION, OBJECT_WORLD, BagWriter, read_bag  # noqa: E402
from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.runs.replay_offline import OfflineOptions, offline_config, replay_offline  # noqa: E402


def make_bag(path: Path, n: int, size: int = 32) -> None:
    """A world and n sampled demonstrations (2/3 expert, 1/3 inverted), 1 ms apart."""
    from rclpy.serialization import serialize_message

    from lirl_ros.nodes import convert

    world = ObjectWorld.generate(size, 2, 0)
    msg = convert.world_to_msg(world)
    rng = np.random.default_rng(0)
    demos = sample_demonstrations(world.mdp, world.true_reward, n - n // 3, 8, 1.0, rng)
    demos += sample_demonstrations(world.mdp, world.true_reward, n // 3, 8, -1.0, rng)
    t0 = 1_700_000_000_000_000_000
    with BagWriter(path, fsync=False) as bag:
        bag.add_topic("/objectworld/world", OBJECT_WORLD, "latched")
        bag.add_topic("/demonstrations", DEMONSTRATION)
        bag.write("/objectworld/world", t0, serialize_message(msg))
        for i, d in enumerate(demos):
            bag.write("/demonstrations", t0 + (i + 1) * 1_000_000, serialize_message(
                convert.demonstration_to_msg(d.states, d.actions, d.proficiency, msg.world_id,
                                             "bench", i)))


def bench_offline(n: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench"
        make_bag(path, n)
        started = time.perf_counter()
        count = sum(1 for m in read_bag(path) if m.msg is not None)
        read_s = time.perf_counter() - started
        started = time.perf_counter()
        options = OfflineOptions(learner=offline_config(refit_every_n=0), final_refit=False)
        result = replay_offline(path, options)
        replay_s = time.perf_counter() - started
    assert result.accepted == n and count == n + 1
    print(f"offline, {n} demonstrations, 32x32 world, refits off:")
    print(f"  read + decode only        {count / read_s:>10,.0f} msgs/s  ({read_s:.2f} s)")
    print(f"  replay into OnlineLearner {n / replay_s:>10,.0f} demos/s ({replay_s:.2f} s, "
          f"world set-up included)")


class Stream:
    """A publisher paced on absolute deadlines, and a KEEP_ALL counting subscriber."""

    def __init__(self, context: object) -> None:
        from lirl_interfaces.msg import Demonstration
        from rclpy.node import Node

        from lirl_ros.nodes import convert, qos
        from lirl_ros.nodes.topics import DEMONSTRATIONS_TOPIC

        self.node = Node("bench_stream", context=context)
        self.pub = self.node.create_publisher(Demonstration, DEMONSTRATIONS_TOPIC,
                                              qos.DEMONSTRATIONS_PUBLISHER)
        self.received = 0
        self.node.create_subscription(Demonstration, DEMONSTRATIONS_TOPIC, self._count,
                                      qos.DEMONSTRATIONS_SUBSCRIBER)
        rng = np.random.default_rng(1)
        self.msgs = [convert.demonstration_to_msg(rng.integers(0, 1024, 8),
                                                  rng.integers(0, 5, 8), 1.0, "bench", "b", i)
                     for i in range(1000)]

    def _count(self, msg: object) -> None:
        self.received += 1

    def run(self, rate: float, seconds: float) -> tuple[int, float]:
        """Publish at `rate` for `seconds` (or as fast as it can keep up); (sent, elapsed)."""
        sent, period = 0, 1.0 / rate
        started = time.perf_counter()
        end = started + seconds
        while (now := time.perf_counter()) < end:
            due = started + sent * period
            if now < due:
                time.sleep(due - now)
            self.pub.publish(self.msgs[sent % len(self.msgs)])
            sent += 1
        return sent, time.perf_counter() - started


def one_run(rate: float, seconds: float, recorder: str, tmp: Path) -> str:
    """recorder: 'none', 'in-process' or 'process'."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.parameter import Parameter

    from lirl_ros.nodes.recorder import Recorder

    context = Context()
    rclpy.init(context=context)
    executor = MultiThreadedExecutor(context=context)
    stream = Stream(context)
    executor.add_node(stream.node)
    rec = proc = None
    out = tmp / f"bag-{recorder}"
    if recorder == "in-process":
        rec = Recorder(context=context, parameter_overrides=[
            Parameter("output", value=str(out)), Parameter("topics", value=["/demonstrations"])])
        executor.add_node(rec)
    elif recorder == "process":
        proc = subprocess.Popen(
            [str(Path(sys.executable).parent / "recorder"), "--ros-args", "-p", f"output:={out}",
             "-p", "topics:=[/demonstrations]"], stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 20
        want = 2 if recorder != "none" else 1
        while stream.pub.get_subscription_count() < want and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)  # let the match settle both ways
        stream.received = 0
        sent, elapsed = stream.run(rate, seconds)
        done = time.perf_counter()
        drain = _settle(lambda: (stream.received, rec.message_count if rec else 0))
        received = stream.received
        lag = time.perf_counter() - done - drain[1]
    finally:
        if proc is not None:
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
        executor.shutdown()
        spinner.join(10)
        if rec is not None:
            rec.destroy_node()
        stream.node.destroy_node()
        rclpy.try_shutdown(context=context)
    written = ""
    if recorder != "none":
        count = sum(1 for _ in read_bag(out, decode=False))
        written = f", recorder wrote {count:,}"
    return (f"  recorder {recorder:<10} published {sent / elapsed:>7,.0f}/s ({sent:,} in "
            f"{elapsed:.2f} s), subscriber got {received:,} (caught up {max(0.0, lag):.1f} s "
            f"after the last publish){written}")


def _settle(counts: object, quiet: float = 0.5, limit: float = 60.0) -> tuple[object, float]:
    """Wait until counts() stops changing for `quiet` seconds; (last value, quiet)."""
    last, since, deadline = counts(), time.perf_counter(), time.perf_counter() + limit
    while time.perf_counter() < deadline:
        time.sleep(0.05)
        now = counts()
        if now != last:
            last, since = now, time.perf_counter()
        elif time.perf_counter() - since >= quiet:
            break
    return last, quiet


def bench_recording(rate: float, seconds: float) -> None:
    print(f"recording overhead, target {rate:g} demonstrations/s for {seconds:g} s "
          f"(ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, loopback):")
    with tempfile.TemporaryDirectory() as tmp:
        for recorder in ("none", "in-process", "process"):
            print(one_run(rate, seconds, recorder, Path(tmp)), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--rate", type=float, default=1000.0)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--skip-dds", action="store_true")
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    bench_offline(args.n)
    if not args.skip_dds:
        bench_recording(args.rate, args.seconds)


if __name__ == "__main__":
    main()
