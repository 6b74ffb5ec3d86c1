"""The route bench: learned cost maps judged by the routes a planner takes on them.

Run: .venv/bin/python bench/bench_routes.py [--maps 8] [--drives 10 40 160] [--kinds terrain rooms]

Per generated map (core.worlds.zones: walls, keepout and slow zones as layers, a hidden reward;
learning cells of 0.25 m), a good driver routes goal to goal on the hidden cost and a bad one on
its inverse (a third as many drives), both as a planner would (core.engine.routes), and their
routes become demonstrations as a driven path does (MapWorld.path_to_demonstrations: each one
heads for where it ends). Each algorithm fits them under the goal-conditioned demonstrator model
and under the paper's wandering one (demonstrator_model), and a planner routes new start/goal
pairs on the learned cost map (lirl export's 0..99 scale, free space from the fit's
free_reward). Printed, mean and 95% interval over maps: the regret ratio (the planned routes'
price under the hidden cost over the hidden optimum's; 1.00 is as good as the good driver), the
same on the scale where only the best reward is free ("best free"), the share of planned cells
in keepout zones, and the fit's seconds. Tune on these maps, never on a map you were given.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from scipy import stats  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.engine.routes import RouteGraph  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes  # noqa: E402
from lirl_ros.core.robotlog.simulate import route_demonstrations as demonstrations  # noqa: E402
from lirl_ros.core.worlds.mapworld import DEFAULT_MOVES, MapWorld  # noqa: E402
from lirl_ros.core.worlds.validation import random_pairs as new_pairs  # noqa: E402
from lirl_ros.core.worlds.validation import route_regret, routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, zoned_map  # noqa: E402

MODELS = ("goal", "wandering")


def judge(world, reward: np.ndarray, pairs, hidden: RouteGraph,
          free_reward: float | None = None) -> tuple[float, float]:
    """(regret ratio, keepout share) of routes planned on the reward's exported cost map (free
    space from a fit's free_reward)."""
    ratio, planned = route_regret(world, reward, hidden, pairs, free_reward)
    if KEEPOUT_LAYER not in world.layers:
        return ratio, float("nan")
    keepout = world.layers[KEEPOUT_LAYER] > 0
    return ratio, float(np.mean(keepout[np.concatenate(planned)]))


@dataclass(frozen=True)
class MapCase:
    """A route-bench map: the world, the hidden cost's graph, the new pairs, and the most
    drives asked for (good ones, a third as many bad ones), all from the map's seed."""

    world: MapWorld
    hidden: RouteGraph
    pairs: list[tuple[int, int]]
    good: list[np.ndarray]
    bad: list[np.ndarray]

    def counts(self, drives: int) -> DemonstrationCounts:
        """The first `drives` good drives and a third as many bad ones, as demonstrations."""
        world = self.world
        demos = (demonstrations(world, self.good[:drives], 1.0)
                 + demonstrations(world, self.bad[: max(1, drives // 3)], -1.0))
        return DemonstrationCounts.from_demonstrations(demos, world.n_states,
                                                       world.mdp.n_actions, world.mdp.discount)


def map_case(args: argparse.Namespace, kind: str, seed: int, moves: int = DEFAULT_MOVES,
             ) -> MapCase:
    """The route bench's map `kind` `seed` (map_arguments' size) for max(args.drives)."""
    world = zoned_map(args.width, args.height, seed, kind, resolution=0.25, moves=moves)
    hidden = routes_on(world, world.true_reward)
    rng = np.random.default_rng([seed, 7])
    pairs = new_pairs(world, args.pairs, rng, hidden)
    most = max(args.drives)
    good = drive_routes(world, 1.0, most, rng)
    return MapCase(world, hidden, pairs, good, drive_routes(world, -1.0, max(1, most // 3), rng))


def run_map(args: argparse.Namespace, kind: str, seed: int) -> dict[str, float]:
    case = map_case(args, kind, seed, args.moves)
    world, hidden, pairs = case.world, case.hidden, case.pairs
    g = world.geometry
    row: dict[str, float] = {}
    for drives in args.drives:
        counts = case.counts(drives)
        for algorithm in args.algorithms:
            for model in args.models:
                started = time.perf_counter()
                result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed,
                             demonstrator_model=model)
                seconds = time.perf_counter() - started
                key = f"{drives:>4} {algorithm:<6} {model:<9}"
                row[f"{key} regret"], row[f"{key} keepout"] = judge(
                    world, result.reward, pairs, hidden, result.free_reward)
                # the same fit on the scale before free space (its best reward alone free)
                row[f"{key} regret, best free"] = judge(world, result.reward, pairs, hidden)[0]
                row[f"{key} seconds"] = seconds
    optimal = np.concatenate(hidden.routes(pairs))
    row["good driver keepout"] = float(np.mean((world.layers[KEEPOUT_LAYER] > 0)[optimal]))
    row["shortest path regret"], row["shortest path keepout"] = judge(
        world, np.zeros(g.n_cells), pairs, hidden)
    return row


def interval(values: list[float], digits: int = 3) -> str:
    """Mean and the 95% t-interval's half width."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return f"{values.mean():.{digits}f}"
    half = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / math.sqrt(len(values))
    return f"{values.mean():.{digits}f} +- {half:.{digits}f}"


def map_arguments(parser: argparse.ArgumentParser, maps: int) -> None:
    """The route benches' maps: how many per kind, which kinds, their size in cells, and the
    new start/goal pairs planned on each."""
    parser.add_argument("--maps", type=int, default=maps, help="maps per kind")
    parser.add_argument("--kinds", nargs="+", default=["terrain", "rooms"])
    parser.add_argument("--width", type=int, default=120)
    parser.add_argument("--height", type=int, default=60)
    parser.add_argument("--pairs", type=int, default=30, help="new start/goal pairs planned")


def each_map(args: argparse.Namespace) -> Iterator[tuple[str, int]]:
    """(kind, seed) of every map map_arguments asked for, kind by kind."""
    for kind in args.kinds:
        for seed in range(args.maps):
            yield kind, seed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    map_arguments(parser, maps=8)
    parser.add_argument("--drives", type=int, nargs="+", default=[10, 40, 160],
                        help="good drives (a third as many bad ones)")
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "gpirl", "maxent"])
    parser.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS,
                        help="demonstrator models fitted")
    parser.add_argument("--moves", type=int, default=DEFAULT_MOVES, choices=(4, 8),
                        help="the learner's map MDP: 4- or 8-connected (diagonal moves)")
    args = parser.parse_args()
    rows = []
    for kind, seed in each_map(args):
        started = time.perf_counter()
        rows.append(run_map(args, kind, seed))
        print(f"{kind} map {seed} done in {time.perf_counter() - started:.0f} s: " + ", ".join(
            f"{k.split()[1]} {k.split()[0]} {v:.3f}" for k, v in rows[-1].items()
            if k.endswith(" regret") and k.split()[2] == "goal"), flush=True)
    print(f"\n== route bench: {args.width}x{args.height} cells of 0.25 m, {args.kinds}, "
          f"{args.moves}-connected learner, "
          f"{len(rows)} maps, {args.pairs} new pairs each (mean +- 95% interval) ==")
    for key in rows[0]:
        print(f"{key:<40}{interval([r[key] for r in rows])}")


if __name__ == "__main__":
    main()
