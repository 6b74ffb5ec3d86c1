"""Bag throughput: write N Demonstration messages (8 states each), then read and decode them.

Not a test: prints the rates measured in this run. Usage:
    python bench/bench_bags.py [--n 10000] [--dir DIR] [--no-fsync]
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10_000)
    parser.add_argument("--dir", type=Path, default=None, help="where to write (default: tmp)")
    parser.add_argument("--no-fsync", action="store_true", help="flush without fsync")
    args = parser.parse_args()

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
