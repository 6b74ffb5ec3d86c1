"""Does the held-out likelihood pick better LIRL fits than objective (6) at Table II's cells?

Issue 23, item 3: measured on Table II's 10/20/40-demonstration cells before any default
changes. Per world (the sweep's worlds and demonstration pools, core of `lirl bench table2`) and
sample size, a fifth of the demonstrations is held out (at least one; seeded per world and
size), and LIRL is fitted on the rest from `--candidates` restart draws (the fit's `seed`:
each a toolkit fit whose own restarts are picked by objective). Among those candidates:

- judge: the one whose reward gives the held-out demonstrations the lowest NLL per step;
- objective: the one with the highest objective (6), on the same data;
- oracle: the lowest EVD (needs the true reward; a bound, not a rule);

and, on all the demonstrations, the sweep's own fit (seed = world, as Table II runs it) and the
judge's candidate's seed refitted on all of them. Printed: mean EVD of each with 95%
t-intervals over worlds, and paired differences (judge - objective, judge refit - Table II).

    .venv/bin/python bench/judge_table2.py --worlds 32 --sizes 10 20 40 --workers 2
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from bench_routes import interval  # noqa: E402

from lirl_ros.core import DemonstrationCounts, fit  # noqa: E402
from lirl_ros.core.engine.evd import expected_value_difference  # noqa: E402
from lirl_ros.core.worlds.validation import HeldOutDrive, held_out_nll  # noqa: E402
from lirl_ros.runs.table2 import Row, _pool, _world  # noqa: E402

#: The share of a cell's demonstrations held out to judge the candidates.
HOLDOUT = 0.2
#: Seeds of the candidate fits start here (apart from the sweep's seed = world).
CANDIDATE_SEED = 100


def _fit(world, features, demos, seed: int):
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                     world.mdp.discount)
    return fit("lirl", world.mdp, features, counts, seed=seed)


def run_cell(args: tuple[int, int, float, int, int]) -> dict[str, float]:
    """One world and sample size: every fit's EVD and which candidate each rule picked."""
    world_seed, size, negative_fraction, candidates, max_size = args
    started = time.perf_counter()
    world, features = _world(world_seed)
    positives, negatives = Row("lirl", negative_fraction).split(size)
    demos = list(_pool(world_seed, 1.0, max_size)[:positives])
    demos += list(_pool(world_seed, -1.0, max_size)[:negatives])
    rng = np.random.default_rng([world_seed, size, 23])
    held_count = max(1, round(HOLDOUT * len(demos)))
    held_index = set(rng.choice(len(demos), held_count, replace=False).tolist())
    learn = [d for i, d in enumerate(demos) if i not in held_index]
    held = [HeldOutDrive(d, d.states) for i, d in enumerate(demos) if i in held_index]

    def evd_of(reward: np.ndarray) -> float:
        return float(expected_value_difference(world.mdp, world.true_reward, reward).hard)

    seeds = [CANDIDATE_SEED + k for k in range(candidates)]
    fits = [_fit(world, features, learn, s) for s in seeds]
    nll = [held_out_nll(world, f.reward, held) for f in fits]
    evds = [evd_of(f.reward) for f in fits]
    judge = int(np.argmin(nll))
    objective = int(np.argmax([f.objective for f in fits]))
    table = evd_of(_fit(world, features, demos, world_seed).reward)
    judged_refit = evd_of(_fit(world, features, demos, seeds[judge]).reward)
    return {"world": world_seed, "size": size, "table2": table, "judge refit": judged_refit,
            "judge": evds[judge], "objective": evds[objective], "oracle": min(evds),
            "first candidate": evds[0], "judge = objective": float(judge == objective),
            "seconds": time.perf_counter() - started}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=32)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 40])
    parser.add_argument("--negatives", type=float, default=0.3,
                        help="the share of inverted-reward demonstrations (Table II's 30%% row)")
    parser.add_argument("--candidates", type=int, default=4, help="candidate fits per cell")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(w, n, args.negatives, args.candidates, max(args.sizes))
            for n in args.sizes for w in range(args.worlds)]
    rows: list[dict[str, float]] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for done, row in enumerate(pool.map(run_cell, jobs), 1):
            rows.append(row)
            print(f"[{done}/{len(jobs)}] world {row['world']} N={row['size']}: "
                  + ", ".join(f"{k} {row[k]:.4f}" for k in ("table2", "judge", "objective",
                                                          "oracle", "judge refit"))
                  + f" ({row['seconds']:.0f} s)", flush=True)
    keys = ("table2", "judge refit", "first candidate", "objective", "judge", "oracle",
            "judge = objective")
    print(f"\n== held-out judge at Table II's cells: LIRL ({args.negatives:.0%} negatives), "
          f"{args.worlds} worlds, {args.candidates} candidates on {1 - HOLDOUT:.0%} of the "
          "demonstrations (mean EVD +- 95% interval) ==")
    for size in args.sizes:
        cell = [r for r in rows if r["size"] == size]
        print(f"N = {size}")
        for key in keys:
            print(f"  {key:<22}{interval([r[key] for r in cell], 4)}")
        print(f"  {'judge - objective':<22}"
              f"{interval([r['judge'] - r['objective'] for r in cell], 4)}")
        print(f"  {'judge refit - table2':<22}"
              f"{interval([r['judge refit'] - r['table2'] for r in cell], 4)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
