"""The transfer bench: a model learned on one generated map, applied to another, judged by routes.

Run: .venv/bin/python bench/bench_transfer.py [--pairs-per-kind 5] [--drives 40] [--fine 0.125]

Per pair of generated maps A and B of one kind (core.worlds.zones, seeds 2i and 2i + 1; learning
cells of 0.25 m), drivers route on each map's hidden cost as in bench_routes (a good driver and a
bad one, a third as many drives; the same drive counts on both maps) and each algorithm fits
each map's drives (demonstrator_model auto: goal-conditioned for driven paths). A's model goes to
B the way `lirl apply` takes it: save_fit with A's feature names and ranges, load_model, and
core.algorithms.transfer.apply_model on B's features matched by name; and B's to A. Each cost
map (lirl export's 0..99 scale) routes the target map's 30 new start/goal pairs, judged by the
regret ratio of bench_routes (the planned routes' price under the hidden cost over the hidden
optimum's). Per pair of maps, the two directions are averaged: `transfer` (A's model on B, B's on
A) against `home` (each map's own fit), and their difference pair by pair.

`--fine` also draws B again with cells of that size (the same cells, walls, zones and hidden cost
per cell, so the same routing problem; only the metric features change, clearances halve at
0.125 m) and applies A's 0.25 m model there (`fine transfer`) against B's own drives, the same
cells, fitted on the fine map (`fine home`). Printed: mean and 95% t-interval over pairs of maps.
Tune on these maps, never on a map you were given.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from bench_routes import demonstrations, interval, judge, new_pairs  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.algorithms.transfer import AppliedReward, apply_model  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.engine.routes import RouteGraph  # noqa: E402
from lirl_ros.core.online.storage import SavedModel, load_model, save_fit  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes  # noqa: E402
from lirl_ros.core.worlds.validation import routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402

RESOLUTION = 0.25


@dataclass
class Case:
    """One map: its world, the hidden cost's route graph, the new pairs and the drives."""

    name: str
    seed: int
    world: object
    hidden: RouteGraph
    pairs: list[tuple[int, int]]
    good: list[np.ndarray]
    bad: list[np.ndarray]


def make_case(args: argparse.Namespace, kind: str, seed: int) -> Case:
    world = zoned_map(args.width, args.height, seed, kind, resolution=RESOLUTION)
    hidden = routes_on(world, world.true_reward)
    rng = np.random.default_rng([seed, 7])
    pairs = new_pairs(world, args.routes, rng, hidden)
    good = drive_routes(world, 1.0, args.drives, rng)
    bad = drive_routes(world, -1.0, max(1, args.drives // 3), rng)
    return Case(f"{kind} {seed}", seed, world, hidden, pairs, good, bad)


def fit_saved(algorithm: str, world, case: Case, folder: Path) -> tuple[SavedModel, float]:
    """The fit of `case`'s drives as demonstrations on `world` (the case's own, or it at other
    cells), through model.npz as `lirl apply` reads it; and the fit's seconds."""
    demos = (demonstrations(world, case.good, 1.0) + demonstrations(world, case.bad, -1.0))
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5,
                                                     world.mdp.discount)
    started = time.perf_counter()
    result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=case.seed)
    seconds = time.perf_counter() - started
    path = folder / f"{algorithm}-{case.seed}-{world.geometry.resolution:g}.npz"
    if not save_fit(result, path, world=world):
        raise SystemExit(f"{algorithm} saves no model to apply")
    saved = load_model(path)
    if not np.allclose(saved.fit.reward, result.reward):
        raise SystemExit(f"{algorithm}: model.npz's reward is not the fit's")
    return saved, seconds


def applied(saved: SavedModel, source: str, world, target: str) -> AppliedReward:
    return apply_model(saved.fit, saved.feature_names, saved.feature_ranges, world,
                       model=f"the {source} model", world_name=target)


def worst_outside(result: AppliedReward) -> float:
    """The largest share of free cells outside the trained range over the model's features."""
    return max(result.outside_range.values(), default=0.0)


def run_pair(args: argparse.Namespace, kind: str, a_seed: int, folder: Path
             ) -> tuple[dict[str, float], list[str]]:
    a, b = make_case(args, kind, a_seed), make_case(args, kind, a_seed + 1)
    fine = None
    if args.fine:
        fine = zoned_map(args.width, args.height, b.seed, kind, resolution=args.fine)
        if not (np.array_equal(fine.blocked, b.world.blocked)
                and np.array_equal(fine.true_reward, b.world.true_reward)):
            raise SystemExit(f"{kind} {b.seed} at {args.fine} m is not the same grid")
    row: dict[str, float] = {}
    lines = []
    for algorithm in args.algorithms:
        model_a, sec_a = fit_saved(algorithm, a.world, a, folder)
        model_b, sec_b = fit_saved(algorithm, b.world, b, folder)
        home_a = judge(a.world, model_a.fit.reward, a.pairs, a.hidden, model_a.fit.free_reward)
        home_b = judge(b.world, model_b.fit.reward, b.pairs, b.hidden, model_b.fit.free_reward)
        a_to_b = applied(model_a, a.name, b.world, b.name)
        b_to_a = applied(model_b, b.name, a.world, a.name)
        on_b = judge(b.world, a_to_b.reward, b.pairs, b.hidden, model_a.fit.free_reward)
        on_a = judge(a.world, b_to_a.reward, a.pairs, a.hidden, model_b.fit.free_reward)
        key = f"{algorithm:<6}"
        row[f"{key} home regret"] = (home_a[0] + home_b[0]) / 2
        row[f"{key} transfer regret"] = (on_a[0] + on_b[0]) / 2
        row[f"{key} transfer - home"] = row[f"{key} transfer regret"] - row[f"{key} home regret"]
        row[f"{key} home keepout"] = (home_a[1] + home_b[1]) / 2
        row[f"{key} transfer keepout"] = (on_a[1] + on_b[1]) / 2
        row[f"{key} transfer far share"] = (a_to_b.far_share + b_to_a.far_share) / 2
        row[f"{key} transfer outside range"] = (worst_outside(a_to_b) + worst_outside(b_to_a)) / 2
        row[f"{key} fit seconds"] = (sec_a + sec_b) / 2
        line = (f"  {key} home A {home_a[0]:.3f} B {home_b[0]:.3f} | transfer B->A {on_a[0]:.3f}"
                f" A->B {on_b[0]:.3f} | A->B: {a_to_b.summary()}")
        if fine is not None:
            model_fine, _ = fit_saved(algorithm, fine, b, folder)
            a_to_fine = applied(model_a, a.name, fine, f"{b.name} at {args.fine:g} m")
            on_fine = judge(fine, a_to_fine.reward, b.pairs, b.hidden,
                              model_a.fit.free_reward)
            home_fine = judge(fine, model_fine.fit.reward, b.pairs, b.hidden,
                              model_fine.fit.free_reward)
            row[f"{key} A->B regret"] = on_b[0]
            row[f"{key} fine transfer regret"] = on_fine[0]
            row[f"{key} fine home regret"] = home_fine[0]
            row[f"{key} fine - A->B"] = on_fine[0] - on_b[0]
            row[f"{key} fine transfer outside"] = worst_outside(a_to_fine)
            line += (f"\n  {key} fine: A->B {on_fine[0]:.3f} home {home_fine[0]:.3f} | "
                     f"{a_to_fine.summary()}")
        lines.append(line)
    shortest = [judge(c.world, np.zeros(c.world.n_states), c.pairs, c.hidden)[0] for c in (a, b)]
    row["shortest path regret"] = float(np.mean(shortest))
    row["shortest path B regret"] = shortest[1]
    return row, lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs-per-kind", type=int, default=5,
                        help="pairs of maps per kind (seeds 2i, 2i + 1)")
    parser.add_argument("--kinds", nargs="+", default=["terrain", "rooms"])
    parser.add_argument("--width", type=int, default=120)
    parser.add_argument("--height", type=int, default=60)
    parser.add_argument("--drives", type=int, default=40,
                        help="good drives on each map (a third as many bad ones)")
    parser.add_argument("--routes", type=int, default=30, help="new start/goal pairs planned")
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "gpirl", "maxent"])
    parser.add_argument("--fine", type=float, default=0.125,
                        help="B's cells again at this size (m) for A's model; 0 for none")
    args = parser.parse_args()
    rows: list[dict[str, float]] = []
    started_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as folder:
        for kind in args.kinds:
            for i in range(args.pairs_per_kind):
                started = time.perf_counter()
                row, lines = run_pair(args, kind, 2 * i, Path(folder))
                rows.append(row)
                print(f"{kind} maps {2 * i} (A), {2 * i + 1} (B) done in "
                      f"{time.perf_counter() - started:.0f} s; regret ratios:", flush=True)
                print("\n".join(lines), flush=True)
    print(f"\n== transfer bench: {args.width}x{args.height} cells of {RESOLUTION} m, "
          f"{args.kinds}, {len(rows)} pairs of maps, {args.drives} good + "
          f"{max(1, args.drives // 3)} bad drives a map, {args.routes} new pairs each; "
          f"both directions averaged per pair of maps (mean +- 95% interval over pairs) ==")
    for key in rows[0]:
        print(f"{key:<36}{interval([r[key] for r in rows])}")
    for algorithm in args.algorithms:
        diffs = [r[f"{algorithm:<6} transfer - home"] for r in rows]
        print(f"{algorithm:<6} transfer no worse than home (<= +0.05) in "
              f"{sum(d <= 0.05 for d in diffs)}/{len(rows)} pairs of maps")
    print(f"total {time.perf_counter() - started_all:.0f} s")


if __name__ == "__main__":
    main()
