"""Bag throughput: write N Demonstration messages (8 states each), then read and decode them.

Not a test: prints the rates measured in this run. Usage:
    python bench/bench_bags.py [--n 10000] [--dir DIR] [--no-fsync]
    python bench/bench_bags.py --session-kill [--rate 50] [--kill-after 8] [--runs 3]

--session-kill: what SIGKILLing a whole `lirl session` loses. A separate listener process
(KEEP_ALL on /demonstrations) stamps each demonstration's arrival; the session (expert and
inverted demonstrators at --rate each) is killed, its bag repaired, and the bag compared with
what the listener had received by the kill: the recorder's lag (log time - arrival) and the
demonstrations lost, in messages and seconds of stream.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lirl_ros.bags import (  # noqa: E402  (after the path set-up so a source checkout works)
    DEMONSTRATION,
    BagWriter,
    demonstration_message,
    read_bag,
    serialize,
)


def demos(n: int, length: int = 8, seed: int = 0) -> list[dict]:
    """Fields of n random 8-step demonstrations on a 32x32 grid (5 actions)."""
    rng = np.random.default_rng(seed)
    return [
        {
            "demonstrator_id": "expert" if i % 2 == 0 else "inverted",
            "world_id": "bench",
            "sequence": i,
            "proficiency": 1.0 if i % 2 == 0 else -1.0,
            "states": rng.integers(0, 1024, length),
            "actions": rng.integers(0, 5, length),
            "stamp_ns": 1_700_000_000_000_000_000 + i * 1_000_000,
        }
        for i in range(n)
    ]


def rate(n: int, seconds: float) -> str:
    return f"{n / seconds:>12,.0f} msgs/s  ({seconds * 1e3:8.1f} ms)"


LISTENER = """
import sys, time, rclpy
from rclpy.qos import QoSProfile, HistoryPolicy, ReliabilityPolicy
from lirl_interfaces.msg import Demonstration
rclpy.init()
node = rclpy.create_node("bench_listener")
out = open(sys.argv[1], "w", buffering=1)
def got(m):
    out.write(f"{m.demonstrator_id} {m.sequence} {time.time_ns()}\\n")
node.create_subscription(Demonstration, "/demonstrations", got, QoSProfile(
    depth=1000, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
rclpy.spin(node)
"""


def session_kill(rate_each: float, kill_after: float, workdir: Path) -> dict:
    """One killed session: recorder lag percentiles and what the kill lost."""
    import signal
    import subprocess

    from lirl_ros.bags import repair_bag

    arrivals = workdir / "arrivals.txt"
    bag = workdir / "bag"
    env = dict(os.environ)
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(arrivals)], env=env)
    time.sleep(2.0)
    session = subprocess.Popen(
        [sys.executable, "-m", "lirl_ros", "session", "--duration", "600", "--expert-rate",
         str(rate_each), "--inverted-rate", str(rate_each), "--record", str(bag),
         "--out", str(workdir / "out"), "--refit-every", "0"],
        env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(kill_after)
    killed_ns = time.time_ns()
    os.killpg(session.pid, signal.SIGKILL)
    session.wait()
    time.sleep(1.0)
    listener.terminate()
    listener.wait()
    repair_bag(bag)
    heard: dict[tuple[str, int], int] = {}
    for line in arrivals.read_text().splitlines():
        who, seq, at = line.split()
        heard.setdefault((who, int(seq)), int(at))
    recorded = {(m.msg.demonstrator_id, m.msg.sequence): m.timestamp_ns
                for m in read_bag(bag, ["/demonstrations"])}
    lags = sorted((t - heard[k]) / 1e9 for k, t in recorded.items() if k in heard)
    before_kill = {k for k, at in heard.items() if at <= killed_ns}
    lost = sorted(before_kill - set(recorded))
    return {
        "heard_before_kill": len(before_kill),
        "recorded": len(recorded),
        "lost": len(lost),
        "lost_seconds": len(lost) / (2 * rate_each),
        "lag_median": lags[len(lags) // 2] if lags else float("nan"),
        "lag_p99": lags[int(len(lags) * 0.99)] if lags else float("nan"),
        "lag_max": lags[-1] if lags else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--dir", type=Path, default=None, help="where to write (default: tmp)")
    parser.add_argument("--no-fsync", action="store_true", help="flush without fsync")
    parser.add_argument("--session-kill", action="store_true",
                        help="measure what SIGKILLing a recording `lirl session` loses")
    parser.add_argument("--rate", type=float, default=50.0,
                        help="--session-kill: demonstrations/s of each demonstrator")
    parser.add_argument("--kill-after", type=float, default=8.0)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    if args.session_kill:
        for run in range(args.runs):
            with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
                got = session_kill(args.rate, args.kill_after, Path(tmp))
            print(f"run {run}: " + ", ".join(
                f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in got.items()))
        return

    with tempfile.TemporaryDirectory(dir=args.dir) as tmp:
        path = Path(tmp) / "bench_bag"
        data = demos(args.n)
        serialize(demonstration_message(**data[0]), DEMONSTRATION)  # warm up: typestore codegen

        t = time.perf_counter()
        msgs = [demonstration_message(**d) for d in data]
        t_build = time.perf_counter() - t

        t = time.perf_counter()
        raws = [serialize(m, DEMONSTRATION) for m in msgs]
        t_ser = time.perf_counter() - t

        t = time.perf_counter()
        with BagWriter(path, flush_interval=1.0, fsync=not args.no_fsync) as bag:
            bag.add_topic("/demonstrations", DEMONSTRATION)
            for d, raw in zip(data, raws):
                bag.write("/demonstrations", d["stamp_ns"], raw)
        t_write = time.perf_counter() - t
        size = sum(f.stat().st_size for f in path.iterdir())

        t = time.perf_counter()
        n_raw = sum(1 for _ in read_bag(path, decode=False))
        t_raw = time.perf_counter() - t

        t = time.perf_counter()
        decoded = [m.msg for m in read_bag(path)]
        t_dec = time.perf_counter() - t

        t = time.perf_counter()
        back = [(np.asarray(m.states, dtype=np.int64), np.asarray(m.actions, dtype=np.int64))
                for m in decoded]
        t_conv = time.perf_counter() - t

    assert n_raw == args.n and len(back) == args.n
    assert all(np.array_equal(b[0], d["states"]) for b, d in zip(back, data))
    print(f"bag bench: {args.n} Demonstration messages, 8 states each, {size / 2**20:.2f} MiB")
    print(f"  build rosbags msgs    {rate(args.n, t_build)}")
    print(f"  serialize (CDR)       {rate(args.n, t_ser)}")
    print(f"  write raw + close     {rate(args.n, t_write)}   fsync={not args.no_fsync}")
    print(f"  read raw              {rate(args.n, t_raw)}")
    print(f"  read + decode         {rate(args.n, t_dec)}")
    print(f"  to int64 arrays       {rate(args.n, t_conv)}")


if __name__ == "__main__":
    main()
