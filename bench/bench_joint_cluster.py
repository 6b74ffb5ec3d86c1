"""The joint fit over many maps on a Dask cluster against the same fit in one process.

Run: .venv/bin/python bench/bench_joint_cluster.py [--maps 16] [--workers 2] [--cluster ADDRESS]

Generated maps (core.worlds.zones, as bench_joint: walls, keepout and slow zones as layers, the
same hidden rule on all; learning cells of 0.25 m; terrain and rooms taking turns), each with a
good driver's goal-to-goal drives and a third as many from a bad one (driven paths). One joint
fit over all of them (core.worlds.union) runs twice: in this process alone (`lirl replay
--offline` without --cluster), and with each map's likelihood terms on the workers of a Dask
cluster (runs.cluster: `--cluster`; the GP stays here): a LocalCluster of `--workers` worker
processes (one thread each, everything on 127.0.0.1) started by the bench, or an existing one.
Printed: each fit's wall time, the cluster's over one process's (the cluster's start is timed
apart: an existing cluster does not pay it), evaluations, and how far the two fits are apart
(objective, reward). They agree to the solver tolerance, not to rounding: every soft-Bellman
solve stops at the fit's tolerance, the whole union's at its largest residual over all maps,
each map's at its own. So a third fit (`--split-here`, default on) goes map by map in this
process (core.worlds.union.by_world, LocalBlocks: how `lirl replay --offline` fits several maps
without --cluster): the cluster's arithmetic without the cluster, which the cluster's fit must
equal to rounding, and which tells what the split alone gains. `--no-whole` skips the first.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402

from lirl_ros.core.algorithms.registry import fit, parse_options  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.robotlog.simulate import driven_demonstrations  # noqa: E402
from lirl_ros.core.worlds.union import (
    WorldUnion,  # noqa: E402
    by_world,  # noqa: E402
)
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402
from lirl_ros.runs.cluster import connect, on_cluster  # noqa: E402

RESOLUTION = 0.25


def problem(n_maps: int, width: int, height: int, drives: int) -> tuple[WorldUnion, object]:
    """`n_maps` zoned maps (seeds 0..n-1, terrain and rooms in turn) and their drives' counts."""
    worlds, parts = [], []
    for k in range(n_maps):
        world = zoned_map(width, height, k, ("terrain", "rooms")[k % 2], resolution=RESOLUTION)
        demos = driven_demonstrations(world, drives, np.random.default_rng([k, 3]))
        mdp = world.mdp
        worlds.append(world)
        parts.append(DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions,
                                                             mdp.discount))
    union = WorldUnion(worlds)
    return union, union.counts(parts)


def _load() -> str:
    """The 1, 5 and 15 minute load averages."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=16)
    parser.add_argument("--width", type=int, default=40)
    parser.add_argument("--height", type=int, default=30)
    parser.add_argument("--drives", type=int, default=4, help="good drives per map")
    parser.add_argument("--algorithm", default="lirl")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    parser.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="an existing scheduler instead of a LocalCluster")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--whole", action=argparse.BooleanOptionalAction, default=True,
                        help="fit the whole union in this process (as before runs.cluster)")
    parser.add_argument("--split-here", action=argparse.BooleanOptionalAction, default=True,
                        help="also fit map by map in this process (LocalBlocks)")
    args = parser.parse_args()
    options = parse_options(args.option, args.algorithm)

    print(f"{os.cpu_count()} CPUs, load average {_load()} at the start", flush=True)
    started = time.perf_counter()
    union, counts = problem(args.maps, args.width, args.height, args.drives)
    print(f"{args.maps} maps of {args.width} x {args.height} cells, {union.n_states} states, "
          f"{counts.total} drives ({time.perf_counter() - started:.1f} s to build), "
          f"{args.algorithm} {options or ''}", flush=True)

    here, one = None, float("nan")
    if args.whole:
        started, cpu = time.perf_counter(), time.process_time()
        here = fit(args.algorithm, union.mdp, union.feature_matrix, counts, seed=args.seed,
                   **options)
        one = time.perf_counter() - started
        print(f"one process, the whole union: {one:.1f} s ({time.process_time() - cpu:.1f} CPU "
              f"s), {here.iterations} iterations, "
              f"{here.info.get('evaluations', '-')} evaluations, objective "
              f"{here.objective:.6f}", flush=True)

    split_here, blocks_here = None, float("nan")
    if args.split_here:  # the same decomposition without the cluster: what splitting alone does
        started, cpu = time.perf_counter(), time.process_time()
        with by_world(union):  # LocalBlocks
            split_here = fit(args.algorithm, union.mdp, union.feature_matrix, counts,
                             seed=args.seed, **options)
        blocks_here = time.perf_counter() - started
        print(f"one process, map by map (LocalBlocks): {blocks_here:.1f} s "
              f"({time.process_time() - cpu:.1f} CPU s), "
              f"{split_here.iterations} iterations, "
              f"{split_here.info.get('evaluations', '-')} evaluations, objective "
              f"{split_here.objective:.6f}", flush=True)

    cluster = None
    started = time.perf_counter()
    if args.cluster is None:
        from distributed import LocalCluster

        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address="127.0.0.1:0")
        address = cluster.scheduler_address
    else:
        address = args.cluster
    client = connect(address)
    workers = len(client.scheduler_info(n_workers=-1)["workers"])
    print(f"cluster at {address}: {workers} workers ({time.perf_counter() - started:.1f} s to "
          "start and connect)", flush=True)
    try:
        started, cpu = time.perf_counter(), time.process_time()
        with on_cluster(union, client) as split:
            there = fit(args.algorithm, union.mdp, union.feature_matrix, counts,
                        seed=args.seed, **options)
            placed = list(split.runner.placed.values())
        spread, cpu = time.perf_counter() - started, time.process_time() - cpu
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    blocks = [w for p in placed for w in p.workers]
    per_worker = sorted(blocks.count(w) for w in set(blocks))
    print(f"cluster: {spread:.1f} s ({cpu:.1f} CPU s here), {there.iterations} iterations, "
          f"{there.info.get('evaluations', '-')} evaluations, objective {there.objective:.6f} "
          f"(blocks per worker {per_worker}, {len(placed)} sets of terms, "
          f"{sum(p.rebuilt for p in placed)} rebuilt)", flush=True)
    calls = sum(p.calls for p in placed)
    print(f"  of which {calls} calls to the workers took {sum(p.seconds for p in placed):.1f} s "
          f"here, their blocks {sum(p.worker_seconds for p in placed):.1f} CPU s on the "
          "workers (both summed)", flush=True)

    print(f"load average {_load()} at the end (what else ran on the machine shares its CPUs)")
    print(f"wall time ratio, cluster / one process: {spread / one:.2f} against the whole union, "
          f"{spread / blocks_here:.2f} against map by map")
    agree = True
    if here is not None:
        scale = float(np.ptp(here.reward))
        difference = float(np.abs(there.reward - here.reward).max())
        correlation = float(np.corrcoef(there.reward, here.reward)[0, 1])
        relative = abs(there.objective - here.objective) / abs(here.objective)
        agree = relative < 1e-4 and difference < 1e-2 * scale
        print(f"cluster against the whole union: objective relative difference {relative:.2e}, "
              f"reward max |difference| {difference:.3g} of a range {scale:.3g} "
              f"({difference / scale:.2e}), correlation {correlation:.8f}: "
              f"{'they agree' if agree else 'THEY DIFFER'} (to the solver tolerance)")
    if split_here is not None:
        scale = float(np.ptp(split_here.reward))
        same = float(np.abs(there.reward - split_here.reward).max())
        equal = same <= 1e-9 * scale and abs(there.objective - split_here.objective) <= 1e-9 * abs(
            split_here.objective)
        print(f"cluster against map by map: objective {there.objective:.10f} and "
              f"{split_here.objective:.10f}, reward max |difference| {same:.3g}: "
              f"{'equal to rounding' if equal else 'NOT EQUAL'} (the same arithmetic)")
        agree = agree and equal
    if not agree:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
