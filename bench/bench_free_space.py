"""Where a learned cost map's free space starts: the route bench's fits, replanned under each.

Run: .venv/bin/python bench/bench_free_space.py [--maps 6] [--drives 10 40] [--quantiles ...]

The route bench's maps, drivers and new pairs (bench_routes); each algorithm fits each map's
drives once (goal-conditioned, the learner's defaults), and its routes are planned on cost
maps whose free space starts at: the q-th quantile of the reward over the good drivers' steps
(core.algorithms.results.free_reward_of, the package's rule at FREE_QUANTILE), the q-th
quantile over all free cells (an anchor that ignores the drives), and the best reward alone
(the scale before free space). Printed, the regret ratio per anchor, mean and 95% interval
over maps, each fit planned under every anchor in the same run. Tune on these maps, never on a
map you were given.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from bench_routes import each_map, interval, map_arguments, map_case  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.algorithms.results import FREE_QUANTILE, free_reward_of  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.worlds.validation import route_regret  # noqa: E402


def anchors(reward: np.ndarray, counts: DemonstrationCounts, free: np.ndarray,
            quantiles: list[float]) -> dict[str, float | None]:
    """Each anchor's free reward: by the drivers' steps, by the free cells, the best alone."""
    out: dict[str, float | None] = {"best reward": None}
    for q in quantiles:
        out[f"steps {q:g}"] = free_reward_of(reward, counts.good_departures, q)
        out[f"cells {q:g}"] = float(np.quantile(reward[free], q, method="inverted_cdf"))
    return out


def run_map(args: argparse.Namespace, kind: str, seed: int) -> dict[str, float]:
    case = map_case(args, kind, seed)
    world = case.world
    row: dict[str, float] = {}
    for drives in args.drives:
        counts = case.counts(drives)
        for algorithm in args.algorithms:
            reward = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed).reward
            for name, level in anchors(reward, counts, ~world.blocked, args.quantiles).items():
                row[f"{drives:>4} {algorithm:<6} {name}"] = route_regret(
                    world, reward, case.hidden, case.pairs, level)[0]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    map_arguments(parser, maps=6)
    parser.add_argument("--drives", type=int, nargs="+", default=[10, 40],
                        help="good drives (a third as many bad)")
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "gpirl", "maxent"])
    parser.add_argument("--quantiles", type=float, nargs="+",
                        default=[0.02, 0.05, FREE_QUANTILE, 0.25, 0.5])
    args = parser.parse_args()
    rows = []
    for kind, seed in each_map(args):
        started = time.perf_counter()
        rows.append(run_map(args, kind, seed))
        print(f"{kind} map {seed} done in {time.perf_counter() - started:.0f} s", flush=True)
    print(f"\n== free space: {len(rows)} maps, {args.pairs} new pairs each, regret ratio "
          f"(mean +- 95% interval); the package's rule: steps {FREE_QUANTILE:g} ==")
    for key in rows[0]:
        print(f"{key:<28}{interval([r[key] for r in rows])}")


if __name__ == "__main__":
    main()
