"""Learning on a map's own 5 cm cells: seconds, peak memory and routes, cold against a coarse start.

Run: .venv/bin/python bench/bench_native.py [--section quality|target|large|all] [--maps 4]
     [--fixed-scales 1 ...] [--only RUN ...] [--coarse-refine N ...] [--target-refine N ...]

Sections (each fit in a forked child, so its peak resident memory, ru_maxrss, is its own: the
world, the counts and the fit; the parent's pages it touches count too):
1. quality: --maps generated terrain maps (core.worlds.zones, --width x --height cells of 5 cm,
   default 300 x 150), 150 good drives routing goal to goal on the hidden cost and 50 bad ones
   on its inverse; per algorithm (LIRL, MaxEnt) a cold fit on the map's cells and the learner's
   fit (core.online.refit.fit_on_world: a coarse start on 0.25 m cells, then one warm run on
   the map's), and LIRL on 0.25 m learning cells alone with its cost map predicted per map cell;
   the regret ratio of routes planned between new pairs on the cost map under the hidden cost
   (1.00: as good as the good drivers), seconds and peak memory, mean and 95% interval over maps;
   --fixed-scales adds LIRL's coarse start at fixed step scales (an ablation of the chosen one),
   --coarse-refine adds the coarse start with its run on the map's cells capped at N
   iterations (refit.coarse_refine), --only keeps the named runs;
2. target: issue 23's 604 x 307 map (185,428 cells) with 200 drives: LIRL and MaxEnt through
   fit_on_world (at each --target-refine cap; 0: none), seconds and peak memory against 60 s
   and 2 GB, LIRL's seconds over MaxEnt's;
3. large: the 1006 x 1674 map at 3 cm (1.68 M cells), 200 drives, against 10 min and 8 GB.
docs/maps.md, "Coarse starts"; results in docs/results/native.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from bench_routes import interval  # noqa: E402
from tqdm import tqdm  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.algorithms.step_scale import with_scaled_steps  # noqa: E402
from lirl_ros.core.algorithms.transfer import reward_on_map  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.online.config import LearnerConfig, RefitPolicy  # noqa: E402
from lirl_ros.core.online.refit import fit_on_world  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes, route_demonstrations  # noqa: E402
from lirl_ros.core.worlds.coarse import coarse_counts, coarse_world  # noqa: E402
from lirl_ros.core.worlds.mapworld import pooled_map_world  # noqa: E402
from lirl_ros.core.worlds.validation import random_pairs, route_regret, routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402

TARGETS = {"target": (60.0, 2.0), "large": (600.0, 8.0)}  # seconds, GB
COARSE_CELL = 0.25


def counts_of(world, good, bad) -> DemonstrationCounts:
    demos = route_demonstrations(world, good, 1.0) + route_demonstrations(world, bad, -1.0)
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                   world.mdp.discount)


def pooled_counts(fine, world, good, bad) -> DemonstrationCounts:
    """The drives (cells of `fine`) as a robot log's paths become demonstrations on `world`."""
    demos = [d for routes, level in ((good, 1.0), (bad, -1.0)) for cells in routes
             for d in world.path_to_demonstrations(fine.geometry.cell_centres(cells))
             .with_proficiency(level)]
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                   world.mdp.discount)


def _in_child(task, *args):
    """task(*args) in a forked child: (its value, seconds, peak resident GB)."""
    context = multiprocessing.get_context("fork")
    with context.Pool(1, maxtasksperchild=1) as pool:
        return pool.apply(_timed, (task, *args))


def _timed(task, *args):
    started = time.perf_counter()
    value = task(*args)
    seconds = time.perf_counter() - started
    return value, seconds, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def _cold(world, counts, algorithm: str, seed: int):
    result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed)
    return result.reward, {}


def _learner(world, counts, algorithm: str, seed: int, coarse: float, refine: int = 0):
    config = LearnerConfig(algorithm=algorithm, seed=seed,
                           refit=RefitPolicy(coarse_start=coarse, coarse_refine=refine))
    result = fit_on_world(config, world, world.feature_matrix, counts)
    return result.reward, {"free_reward": result.free_reward,
                           **{k: v for k, v in result.info.items() if k.startswith("coarse")}}


def _fixed_scale(world, counts, algorithm: str, seed: int, alpha: float):
    """The coarse start with its step scale fixed at alpha instead of chosen (an ablation of
    fit_on_world's choice: the same pieces, the choice left out)."""
    coarse = coarse_world(world, COARSE_CELL)
    first = fit(algorithm, coarse.mdp, coarse.feature_matrix,
                coarse_counts(world, coarse, counts), seed=seed)
    start = with_scaled_steps(first, alpha, world.feature_matrix)
    try:
        result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed, init=start)
    except FloatingPointError:  # refused where it starts: what fit_on_world falls back from
        return None, {}
    return result.reward, {"free_reward": result.free_reward}


def _coarse_only(fine, good, bad, algorithm: str, seed: int):
    g = fine.geometry
    world = pooled_map_world(g, fine.occupancy, fine.layers, COARSE_CELL, moves=fine.moves)
    result = fit(algorithm, world.mdp, world.feature_matrix,
                 pooled_counts(fine, world, good, bad), seed=seed)
    return (reward_on_map(world, result.reward, result, predict=True).reward,
            {"free_reward": result.free_reward})


def drives(world, n_good: int, n_bad: int, seed: int):
    rng = np.random.default_rng([seed, 7])
    hidden = routes_on(world, world.true_reward)
    pairs = random_pairs(world, 30, rng, hidden)
    return hidden, pairs, drive_routes(world, 1.0, n_good, rng), drive_routes(world, -1.0,
                                                                              n_bad, rng)


def quality(args: argparse.Namespace) -> None:
    rows = []
    for seed in tqdm(range(args.maps), desc="maps", unit="map"):
        world = zoned_map(args.width, args.height, seed, "terrain", resolution=0.05)
        hidden, pairs, good, bad = drives(world, 150, 50, seed)
        counts = counts_of(world, good, bad)
        runs = {}
        for algorithm in args.algorithms:
            runs[f"{algorithm} cold"] = (_cold, world, counts, algorithm, seed)
            runs[f"{algorithm} coarse start"] = (_learner, world, counts, algorithm, seed,
                                                 COARSE_CELL)
            for refine in args.coarse_refine:
                runs[f"{algorithm} coarse start, refine {refine}"] = (
                    _learner, world, counts, algorithm, seed, COARSE_CELL, refine)
        runs[f"lirl on {COARSE_CELL} m cells"] = (_coarse_only, world, good, bad, "lirl", seed)
        for alpha in args.fixed_scales:
            runs[f"lirl coarse start, scale {alpha:g}"] = (_fixed_scale, world, counts, "lirl",
                                                          seed, alpha)
        runs = {k: v for k, v in runs.items() if not args.only or k in args.only}
        row = {}
        for name, (task, *task_args) in runs.items():
            (reward, info), seconds, gb = _in_child(task, *task_args)
            if "coarse_step_scale" in info:
                row[f"{name} step scale"] = info["coarse_step_scale"]
            row[f"{name} regret"] = (float("nan") if reward is None else
                                     route_regret(world, reward, hidden, pairs,
                                                  info.get("free_reward"))[0])
            row[f"{name} seconds"], row[f"{name} GB"] = seconds, gb
        row["shortest path regret"] = route_regret(world, np.zeros(world.n_states), hidden,
                                                   pairs)[0]
        rows.append(row)
        tqdm.write(f"map {seed}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()))
    print(f"\n== quality: {args.maps} terrain maps of {args.width} x {args.height} cells of "
          "5 cm, 150 good + 50 bad drives, 30 new pairs (mean +- 95% interval) ==")
    for key in dict.fromkeys(k for r in rows for k in r):  # a fallen-back start has no scale
        values = [r[key] for r in rows if key in r]
        print(f"{key:<36} {interval(values)}" + ("" if len(values) == len(rows) else
                                                 f" ({len(values)} maps)"))


def target(name: str, width: int, height: int, resolution: float,
           args: argparse.Namespace) -> None:
    seconds_target, gb_target = TARGETS[name]
    started = time.perf_counter()
    world = zoned_map(width, height, 0, "terrain", resolution=resolution)
    hidden, pairs, good, bad = drives(world, 150, 50, 0)
    counts = counts_of(world, good, bad)
    print(f"\n== {name}: {width} x {height} cells of {resolution} m ({world.n_states} cells), "
          f"150 good + 50 bad drives; set up in {time.perf_counter() - started:.0f} s ==")
    for refine in args.target_refine:
        seconds = {}
        for algorithm in args.algorithms:
            (reward, info), seconds[algorithm], gb = _in_child(
                _learner, world, counts, algorithm, 0, COARSE_CELL, refine)
            regret = route_regret(world, reward, hidden, pairs, info.get("free_reward"))[0]
            print(f"{algorithm:<7} refine {refine:<4} {seconds[algorithm]:7.1f} s (target "
                  f"{seconds_target:.0f}) peak {gb:5.2f} GB (target {gb_target:.0f}) regret "
                  f"{regret:.3f} {info}", flush=True)
        if "lirl" in seconds and "maxent" in seconds:
            print(f"refine {refine}: lirl / maxent seconds: "
                  f"{seconds['lirl'] / seconds['maxent']:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--section", choices=("quality", "target", "large", "all"),
                        default="all")
    parser.add_argument("--maps", type=int, default=4)
    parser.add_argument("--width", type=int, default=300)
    parser.add_argument("--height", type=int, default=150)
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "maxent"])
    parser.add_argument("--fixed-scales", nargs="*", type=float, default=[],
                        help="also LIRL's coarse start at these fixed step scales")
    parser.add_argument("--only", nargs="*", default=[], help="quality: only these runs")
    parser.add_argument("--coarse-refine", nargs="*", type=int, default=[],
                        help="quality: also the coarse start with its run on the map's cells "
                        "capped at these L-BFGS iterations (refit.coarse_refine)")
    parser.add_argument("--target-refine", nargs="+", type=int, default=[0],
                        help="target and large: the coarse_refine values run (0: no cap)")
    args = parser.parse_args()
    if args.section in ("quality", "all"):
        quality(args)
    if args.section in ("target", "all"):
        target("target", 604, 307, 0.05, args)
    if args.section in ("large", "all"):
        target("large", 1006, 1674, 0.03, args)


if __name__ == "__main__":
    main()
