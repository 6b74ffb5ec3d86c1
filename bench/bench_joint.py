"""The joint-fit bench: one reward learned from several maps' drives against one per map.

Run: .venv/bin/python bench/bench_joint.py [--seeds 5] [--drives 4] [--algorithms lirl maxent]

Per seed, two generated maps (core.worlds.zones: walls, keepout and slow zones as layers, the
same hidden rule on both; learning cells of 0.25 m); a good driver routes goal to goal on each
map's hidden cost and a bad one on its inverse (a third as many drives), their routes become
demonstrations as driven paths do. Each algorithm fits each map alone and both maps at once
(core.worlds.union: one MDP, one reward model), and a planner routes new start/goal pairs on
each map's learned cost map. Printed per map and seed, the regret ratio (the planned routes'
price under the hidden cost over the hidden optimum's; 1.00 is as good as the good driver) of
the single-map fit and of the joint fit, and the mean difference. Tune on these maps, never on
a map you were given.
"""

from __future__ import annotations

import argparse
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.algorithms.results import FitResult  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.robotlog.simulate import driven_demonstrations  # noqa: E402
from lirl_ros.core.worlds.mapworld import MapWorld  # noqa: E402
from lirl_ros.core.worlds.union import WorldUnion  # noqa: E402
from lirl_ros.core.worlds.validation import random_pairs, route_regret, routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402


def map_counts(world: MapWorld, good: int, seed: int) -> DemonstrationCounts:
    """`good` expert drives and a third as many inverted ones, as driven paths."""
    demos = driven_demonstrations(world, good, np.random.default_rng([seed, 3]))
    mdp = world.mdp
    return DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions,
                                                   mdp.discount)


def joint_and_single(worlds: list[MapWorld], counts: list[DemonstrationCounts],
                     algorithm: str, seed: int, pairs: int = 30) -> list[tuple[float, float]]:
    """Per world, (regret of its own fit, regret of the joint fit) on `pairs` new errands."""
    union = WorldUnion(worlds)
    joint = _fitted(algorithm, union.mdp, union.feature_matrix, union.counts(counts), seed)
    rewards = [None] * len(worlds) if joint is None else union.split(joint.reward)
    rows = []
    for world, part, reward in zip(worlds, counts, rewards):
        hidden = routes_on(world, world.true_reward)
        errands = random_pairs(world, pairs, np.random.default_rng([seed, 9]), hidden)
        alone = _fitted(algorithm, world.mdp, world.feature_matrix, part, seed)
        fits = ((None, None) if alone is None else (alone.reward, alone.free_reward),
                (reward, None if joint is None else joint.free_reward))
        rows.append(tuple(math.nan if r is None else
                          route_regret(world, r, hidden, errands, free)[0] for r, free in fits))
    return rows


def _fitted(algorithm: str, mdp, features, counts, seed: int) -> FitResult | None:
    """The fit, or None where it raised (printed: the engine's failure, not ours)."""
    try:
        return fit(algorithm, mdp, features, counts, seed=seed)
    except (RuntimeError, ValueError, ArithmeticError) as error:
        print(f"  {algorithm} fit on {mdp.n_states} states raised {type(error).__name__}: "
              f"{error}", flush=True)
        return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--width", type=int, default=40)
    parser.add_argument("--height", type=int, default=30)
    parser.add_argument("--kind", default="terrain", choices=("terrain", "rooms"))
    parser.add_argument("--drives", type=int, default=4, help="good drives per map")
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "maxent"])
    args = parser.parse_args()
    for algorithm in args.algorithms:
        differences, pairs = [], []
        for seed in range(args.seeds):
            started = time.perf_counter()
            worlds = [zoned_map(args.width, args.height, 2 * seed + k, args.kind,
                                resolution=0.25) for k in (0, 1)]
            counts = [map_counts(w, args.drives, 2 * seed + k) for k, w in enumerate(worlds)]
            rows = joint_and_single(worlds, counts, algorithm, seed)
            for k, (alone, joint) in enumerate(rows):
                differences.append(joint - alone)
                pairs.append((alone, joint))
                print(f"{algorithm:<7} seed {seed} map {k}: alone {alone:.3f}  joint "
                      f"{joint:.3f}", flush=True)
            print(f"  ({time.perf_counter() - started:.0f} s)", flush=True)
        d = np.array(differences)
        compared = np.array(pairs)[np.isfinite(d)]
        d = d[np.isfinite(d)]
        print(f"{algorithm}: regret ratio alone {compared[:, 0].mean():.3f}, joint "
              f"{compared[:, 1].mean():.3f} (mean over the maps compared)")
        print(f"{algorithm}: joint - alone regret ratio, mean {d.mean():+.3f}, worst "
              f"{d.max():+.3f}; joint better on {np.sum(d < 0)}, equal on {np.sum(d == 0)}, "
              f"worse on {np.sum(d > 0)} of {len(d)} maps compared ({len(differences) - len(d)} "
              "with a failed fit)\n", flush=True)


if __name__ == "__main__":
    main()
