"""The cost map a pooled fit hands back, per map cell: predicted from each map cell's features
or each learning cell's value drawn on its map cells.

Run: .venv/bin/python bench/bench_map_cells.py [--maps 6] [--cell-size 0.25] [--drives 40]

Per generated terrain map at the map's resolution (core.worlds.zones at 5 cm: walls, keepout and
slow zones as layers, a hidden reward per map cell), a good driver routes goal to goal on the
hidden cost and a bad one on its inverse, as a planner on the map's own cells would; their
routes become demonstrations on learning cells of --cell-size (pooled_map_world, the robot-log
path), MaxEnt and LIRL fit them, and a planner routes new start/goal pairs on the map's own
cells over the cost map core.algorithms.transfer.reward_on_map gives back, both ways. Printed,
mean and 95% interval over maps: the regret ratio under the hidden cost (1.00: as good as the
good driver) and the shortest path's. docs/maps.md, "The cost map at the map's resolution".
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from bench_routes import interval, new_pairs  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.algorithms.transfer import reward_on_map  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.engine.routes import RouteGraph, planner_cost  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes  # noqa: E402
from lirl_ros.core.worlds.mapio import cost_from_reward  # noqa: E402
from lirl_ros.core.worlds.mapworld import pooled_map_world  # noqa: E402
from lirl_ros.core.worlds.validation import routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402

WAYS = {"predicted": True, "drawn": False}


def regret(graph: RouteGraph, cost: np.ndarray, pairs, hidden: RouteGraph) -> float:
    planned = RouteGraph(graph.width, graph.height, cost).routes(pairs)
    optimal = hidden.routes(pairs)
    return float(np.mean([hidden.price(p) / hidden.price(o) for p, o in zip(planned, optimal)]))


def run_map(args: argparse.Namespace, seed: int) -> dict[str, float]:
    fine = zoned_map(args.width, args.height, seed, "terrain", resolution=0.05)
    g = fine.geometry
    hidden = routes_on(fine, fine.true_reward)
    rng = np.random.default_rng([seed, 7])
    pairs = new_pairs(fine, args.pairs, rng, hidden)
    good = drive_routes(fine, 1.0, args.drives, rng)
    bad = drive_routes(fine, -1.0, max(1, args.drives // 3), rng)
    world = pooled_map_world(g, fine.occupancy, fine.layers, args.cell_size)
    demos = []
    for cells, proficiency in [(r, 1.0) for r in good] + [(r, -1.0) for r in bad]:
        conversion = world.path_to_demonstrations(g.cell_centres(cells))
        demos += conversion.with_proficiency(proficiency)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5,
                                                     world.mdp.discount)
    row: dict[str, float] = {}
    for algorithm in args.algorithms:
        started = time.perf_counter()
        result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed)
        row[f"{algorithm:<6} fit seconds"] = time.perf_counter() - started
        for way, predict in WAYS.items():
            on_map = reward_on_map(world, result.reward, result, predict=predict)
            assert on_map.how == way, on_map.how
            cost = planner_cost(cost_from_reward(on_map.reward, fine.blocked), fine.blocked)
            row[f"{algorithm:<6} {way:<9} regret"] = regret(hidden, cost, pairs, hidden)
    row["shortest path regret"] = regret(
        hidden, planner_cost(np.zeros(g.n_cells), fine.blocked), pairs, hidden)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=6)
    parser.add_argument("--width", type=int, default=300, help="map cells of 5 cm")
    parser.add_argument("--height", type=int, default=150)
    parser.add_argument("--cell-size", type=float, default=0.25, help="learning cell (m)")
    parser.add_argument("--drives", type=int, default=40)
    parser.add_argument("--pairs", type=int, default=30)
    parser.add_argument("--algorithms", nargs="+", default=["maxent", "lirl"])
    args = parser.parse_args()
    rows = []
    for seed in range(args.maps):
        started = time.perf_counter()
        rows.append(run_map(args, seed))
        print(f"terrain map {seed} done in {time.perf_counter() - started:.0f} s: " + ", ".join(
            f"{k.strip()} {v:.3f}" for k, v in rows[-1].items() if "regret" in k), flush=True)
    print(f"\n== {args.width}x{args.height} map cells of 0.05 m, learning cells of "
          f"{args.cell_size} m, {args.maps} terrain maps, {args.drives} drives, {args.pairs} "
          "new pairs (mean +- 95% interval) ==")
    for key in rows[0]:
        print(f"{key:<28} {interval([r[key] for r in rows])}")


if __name__ == "__main__":
    main()
