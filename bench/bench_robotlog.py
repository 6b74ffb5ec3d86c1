"""A robot's own log in, a Nav2 cost map out, judged by a planner on the hidden cost.

Run: .venv/bin/python bench/bench_robotlog.py [--seeds 0 1 2] [--width 604 --height 307]

Per seed: a generated map at 5 cm (core.worlds.zones: terrain walls, keepout and slow zones as
Nav2 filter masks, a hidden reward), a good robot driving goal to goal on the hidden reward
(odometry in odom, map -> odom drifting on /tf, an amcl-like pose as well) and a bad robot on
its inverse (amcl-like poses only), written with rosbags' own writer as a foreign bag, then
replayed offline with --cell-size (the learner on pooled cells, the cost map back in the map's
geometry). A planner (core.engine.routes: 8-connected Dijkstra) routes new start/goal pairs on
the learned cost map and on the hidden cost; printed per seed and as means with 95% intervals:

- keepout share: the share of planned cells inside keepout zones (the good robot's own routes
  beside it), and the regret ratio: the planned routes' price under the hidden cost over the
  hidden optimum's (1.00 = as good as the good robot; a shortest path ignoring every layer for
  scale), for the cost map predicted per map cell and drawn from the learning cells
  (predict_map_cells);
- the same log replayed from the good robot's amcl-like poses instead of its odometry: the mean
  absolute difference of the two cost maps (of 99) and its regret ratio;
- the replay's wall time on this machine (the target: a 604 x 307 log within two minutes).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from bench_routes import interval  # noqa: E402

from lirl_ros.bags.robotlog import LogTopics, write_robot_log_bag  # noqa: E402
from lirl_ros.core.engine.routes import RouteGraph, planner_cost  # noqa: E402
from lirl_ros.core.online.config import learner_config  # noqa: E402
from lirl_ros.core.robotlog.simulate import RobotLogger, drive_routes  # noqa: E402
from lirl_ros.core.worlds.mapinput import layer_to_grid  # noqa: E402
from lirl_ros.core.worlds.mapio import read_map  # noqa: E402
from lirl_ros.core.worlds.validation import random_pairs, routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, SPEED_LAYER, zoned_map  # noqa: E402
from lirl_ros.runs.replay_offline import OfflineOptions, replay_offline, write_outputs  # noqa: E402

MASKS = ("/keepout_filter_mask", "/speed_filter_mask")


def write_bag(world, path: Path, good: int, bad: int, seed: int) -> Path:
    """The two robots' log as a foreign bag (the good robot's amcl-like poses on /good_amcl)."""
    rng = np.random.default_rng([seed, 2])
    good_log = RobotLogger().log(world, drive_routes(world, 1.0, good, rng), rng)
    bad_log = RobotLogger(start=1000.2).log(world, drive_routes(world, -1.0, bad, rng), rng)
    grids = {"/map": (world.occupancy, world.geometry),
             MASKS[0]: (layer_to_grid(world.layers[KEEPOUT_LAYER]), world.geometry),
             MASKS[1]: (layer_to_grid(world.layers[SPEED_LAYER]), world.geometry)}
    robots = [(good_log, LogTopics(odometry="/odom", localiser="/good_amcl", goals="/goal_pose")),
              (bad_log, LogTopics(localiser="/amcl_pose", transforms=False))]
    return write_robot_log_bag(path, grids, robots, 999.0)


def learned_costmap(bag: Path, good_topic: str, cell_size: float, algorithm: str,
                    out: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """The cost maps (map geometry, 0..100) a replay from `good_topic` writes, predicted per
    map cell and drawn from the learning cells (predict_map_cells), and its seconds."""
    config = learner_config(algorithm=algorithm, world_source="map", feature_topics=MASKS,
                            cell_size=cell_size, refit_every_n=0, refit_period=0.0)
    options = OfflineOptions(learner=config, map_topic="/map", goal_topic="/goal_pose",
                             pose_topics={good_topic: 1.0, "/amcl_pose": -1.0})
    started = time.perf_counter()
    result = replay_offline(bag, options)
    seconds = time.perf_counter() - started
    write_outputs(result, out, algorithm, bag.name, plots=False)
    predicted = read_map(out / "costmap.yaml").occupancy.astype(float)
    result.predict_map_cells = False
    write_outputs(result, out / "drawn", algorithm, bag.name, plots=False)
    return predicted, read_map(out / "drawn" / "costmap.yaml").occupancy.astype(float), seconds


def judge(world, costmap: np.ndarray, pairs: list[tuple[int, int]],
          hidden: RouteGraph) -> tuple[float, float]:
    """(keepout share of the routes planned on `costmap`, their regret ratio)."""
    g = world.geometry
    planned = RouteGraph(g.width, g.height, planner_cost(costmap, world.blocked)).routes(pairs)
    optimal = hidden.routes(pairs)
    keepout = world.layers[KEEPOUT_LAYER] > 0
    share = float(np.mean(keepout[np.concatenate(planned)]))
    ratio = float(np.mean([hidden.price(p) / hidden.price(o) for p, o in zip(planned, optimal)]))
    return share, ratio


def run_seed(args: argparse.Namespace, seed: int, tmp: Path) -> dict[str, float]:
    world = zoned_map(args.width, args.height, seed, resolution=0.05)
    g = world.geometry
    hidden = routes_on(world, world.true_reward)
    bag = write_bag(world, tmp / f"log{seed}", args.good, args.bad, seed)
    pairs = random_pairs(world, args.pairs, np.random.default_rng([seed, 3]), hidden)
    row: dict[str, float] = {}
    for algorithm in args.algorithms:
        odom, drawn, seconds = learned_costmap(bag, "/odom", args.cell_size, algorithm,
                                               tmp / f"{algorithm}{seed}odom")
        row[f"{algorithm} keepout"], row[f"{algorithm} regret"] = judge(world, odom, pairs, hidden)
        row[f"{algorithm} drawn regret"] = judge(world, drawn, pairs, hidden)[1]
        row[f"{algorithm} seconds"] = seconds
        if algorithm == args.algorithms[0]:
            amcl, _, _ = learned_costmap(bag, "/good_amcl", args.cell_size, algorithm,
                                         tmp / f"{algorithm}{seed}amcl")
            free = ~world.blocked
            row["amcl-odom cost difference"] = float(np.mean(np.abs(amcl - odom)[free]))
            row["amcl regret"] = judge(world, amcl, pairs, hidden)[1]
    optimal = np.concatenate(hidden.routes(pairs))
    row["good robot keepout"] = float(np.mean((world.layers[KEEPOUT_LAYER] > 0)[optimal]))
    row["shortest-path keepout"], row["shortest-path regret"] = judge(
        world, np.zeros(g.n_cells), pairs, hidden)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--width", type=int, default=604)
    parser.add_argument("--height", type=int, default=307)
    parser.add_argument("--cell-size", type=float, default=0.25)
    parser.add_argument("--good", type=int, default=40, help="good robot's drives")
    parser.add_argument("--bad", type=int, default=15, help="bad robot's drives")
    parser.add_argument("--pairs", type=int, default=30, help="new start/goal pairs planned")
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "maxent"])
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in args.seeds:
            rows.append(run_seed(args, seed, Path(tmp)))
            print(f"seed {seed}: " + ", ".join(f"{k} {v:.3f}" for k, v in rows[-1].items()),
                  flush=True)
    print(f"\n== {args.width}x{args.height} at 0.05 m, learning cell {args.cell_size} m, "
          f"{args.good} good + {args.bad} bad drives, {args.pairs} new pairs, "
          f"{len(rows)} maps (mean +- 95% interval) ==")
    for key in rows[0]:
        print(f"{key:<28}{interval([r[key] for r in rows])}")


if __name__ == "__main__":
    main()
