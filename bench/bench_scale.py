"""LIRL at the size of a real map: 200x200 cells, 300 drives of 40 steps.

Run: .venv/bin/python bench/bench_scale.py [--quick] [--only SECTION] [--out docs/results/scale]

Prints, all measured in this run (2-core shared machine, one BLAS thread):
1. the 200x200 map world: a full LIRL fit (toolkit restart scheme) on 210 good and 90 bad
   drives, then a warm refit after 20 more drives (14 good, 6 bad); seconds, EVD, the child
   process's peak resident memory (ru_maxrss: everything the process held, the world included),
   each against its target (60 s, 5 s, 2 GB);
2. EVD of the default (inducing points on distinct feature rows) against the exact toolkit model
   (every visited state an inducing point, inducing_rows="states") where the exact one finishes:
   64x64 and 100x100 with --compare-drives drives (50, 70% good: with 300 the exact model's
   m^3 algebra at m ~ 2,800-4,000 costs 12 s an evaluation at 64x64, tens of minutes a fit);
3. the 128x128 objectworld with 256 demonstrations (30% negative, 8 steps): default against
   exact, seconds and EVD (target 30 s, EVD no worse);
4. cost per objective evaluation against cells (64^2 .. 256^2, 300 drives) and against visited
   cells (200x200, 50 .. 1200 drives), split into the soft-Bellman likelihood (solves and
   occupancies of both proficiency groups) and the GP algebra (kernel, K_uu algebra, gradient
   contraction), with the dominant term; a plot of both tables (--out);
5. core.mapgen's 200x200 terrain and rooms maps (continuous roughness, NaN unknowns): 210 good +
   90 bad drives of 40 steps from start_distribution, full fit (default: pivoted-Cholesky
   inducing rows), warm refit after 20 more, peak memory, EVD against the zero reward's; a plot
   of truth and learned reward (--out, maps_reward.png); and at 64x64 (--compare-drives
   drives, seeds 0..2) pivoted against the exact model. --only runs one section.

Sections 1-4 build their world from arrays (the pinned map-world motion model: stay / y+1 / x+1 / y-1 /
x-1, determinism 0.7 with (1-p)/4 slips, moves into blocked cells or off the map stay, blocked
cells absorbing; 8 features: two layers, a blocked indicator, five distance-to-obstacle
indicators): the 200x200 indicator world with few distinct feature rows; section 5 the continuous maps
(docs/lirl.md, 'Large maps', 'Pivoted inducing rows').
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

from lirl_ros.core import (  # noqa: E402
    DemonstrationCounts,
    ObjectWorld,
    fit,
    sample_demonstrations,
)
from lirl_ros.core.algorithms.lirl import LIRLObjective, select_inducing_states  # noqa: E402
from lirl_ros.core.algorithms.lirl import objective as lirl_module  # noqa: E402
from lirl_ros.core.engine.evd import evd  # noqa: E402
from lirl_ros.core.engine.mdp import MDP  # noqa: E402
from lirl_ros.core.worlds.mapgen import generate_map  # noqa: E402
from lirl_ros.core.worlds.world import GridGeometry, GridWorld, start_distribution  # noqa: E402

OFFSETS = np.array([[0, 0], [0, 1], [1, 0], [0, -1], [-1, 0]])
DISTANCES = (1.0, 2.0, 3.0, 5.0, 8.0)
TARGETS = {"fit": 60.0, "warm": 5.0, "memory_gb": 2.0, "objectworld": 30.0}
#: Measured on the code before the large-maps round (commit bf2114f), this machine (docs/lirl.md's journal:
#: docs/journal/2026-12-16-large-maps-distinct-rows-and-pivoted-cholesky.md).
BEFORE = {"objectworld_s": 130.5, "objectworld_evd": 0.009}


def map_world(n: int, seed: int = 0, determinism: float = 0.7, discount: float = 0.9):
    """An n x n map world from arrays: rectangles of obstacles, two blob layers, the truth."""
    rng = np.random.default_rng(seed)
    blocked = np.zeros((n, n), dtype=bool)
    for _ in range(n * n // 400):
        w, h = rng.integers(2, max(3, n // 12), size=2)
        x, y = rng.integers(0, n, size=2)
        blocked[y : y + h, x : x + w] = True
    blocked[[0, -1], :] = True
    blocked[:, [0, -1]] = True
    yy, xx = np.mgrid[:n, :n]

    def blobs() -> np.ndarray:
        field = np.zeros((n, n), dtype=bool)
        for _ in range(max(2, n * n // 1600)):
            cx, cy = rng.uniform(0, n, 2)
            radius = rng.uniform(0.5, 1.5) * n / 20
            field |= (xx - cx) ** 2 + (yy - cy) ** 2 < radius**2
        return field & ~blocked

    lane, rough = blobs(), blobs()
    distance = ndimage.distance_transform_edt(~blocked)
    columns = [lane, rough, blocked] + [(distance <= d) & ~blocked for d in DISTANCES]
    features = np.column_stack([c.ravel().astype(np.float64) for c in columns])
    truth = (2.0 * (lane & ~rough) - 3.0 * rough - 4.0 * ((distance <= 2) & ~blocked)).ravel()
    n_states = n * n
    states = np.arange(n_states)
    ys, xs = np.divmod(states, n)
    free_blocked = blocked.ravel()
    outcome = np.empty((n_states, 5), dtype=np.int64)
    for a, (dx, dy) in enumerate(OFFSETS):
        nx, ny = xs + dx, ys + dy
        inside = (nx >= 0) & (nx < n) & (ny >= 0) & (ny < n)
        target = np.where(inside, ny * n + nx, states)
        target[~inside] = states[~inside]
        outcome[:, a] = np.where(free_blocked[target] | free_blocked, states, target)
    successors = np.broadcast_to(outcome[:, None, :], (n_states, 5, 5)).copy()
    probabilities = np.full((n_states, 5, 5), (1.0 - determinism) / 4)
    probabilities[:, np.arange(5), np.arange(5)] = determinism
    names = ("lane", "rough", "blocked") + tuple(f"obstacle within {d:g}" for d in DISTANCES)
    return GridWorld(
        f"bench-map{n}s{seed}", GridGeometry(n, n, 0.1), MDP(successors, probabilities, discount),
        features, names, truth, free_blocked,
    )


def drives(world: GridWorld, good: int, bad: int, seed: int, length: int = 40) -> list:
    """good expert (+1) and bad (-1) drives of `length` steps from free cells."""
    start = start_distribution(world)
    out = sample_demonstrations(world.mdp, world.true_reward, good, length, 1.0, rng=seed,
                                start=start)
    out += sample_demonstrations(world.mdp, world.true_reward, bad, length, -1.0, rng=seed + 1,
                                 start=start)
    return out


def counts_of(world, demos) -> DemonstrationCounts:
    return DemonstrationCounts.from_demonstrations(
        demos, world.n_states, world.mdp.n_actions, world.mdp.discount
    )


def visited(counts: DemonstrationCounts) -> int:
    return int(np.count_nonzero(counts.state_action.sum(axis=(0, 2))))


def score(world, reward: np.ndarray) -> float:
    return evd(world.mdp, world.true_reward, reward, start=start_distribution(world))


def child_fit(n: int) -> dict:
    """Section 1 in a fresh process, so that ru_maxrss is this fit's peak."""
    world = map_world(n)
    demos = drives(world, 210, 90, seed=1)
    counts = counts_of(world, demos)
    first = fit("lirl", world.mdp, world.feature_matrix, counts)
    more = counts.copy()
    for demo in drives(world, 14, 6, seed=11):
        more.add(demo)
    warm = fit("lirl", world.mdp, world.feature_matrix, more, init=first)
    return {
        "cells": world.n_states, "visited": visited(counts), "rows": int(
            len(np.unique(world.feature_matrix, axis=0))),
        "fit_s": first.seconds, "fit_evd": score(world, first.reward),
        "m": first.info["inducing_points"], "evaluations": first.info["evaluations"],
        "warm_s": warm.seconds, "warm_evd": score(world, warm.reward),
        "warm_m": warm.info["inducing_points"], "warm_evaluations": warm.info["evaluations"],
        "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }


def child_map(kind: str, n: int, seed: int, options: dict, save: str = "") -> dict:
    """Section 5's fit in a fresh process: a generated map, full fit, warm refit, EVDs, peak."""
    world = generate_map(n, n, seed, kind=kind)
    counts = counts_of(world, drives(world, 210, 90, seed=1))
    first = fit("lirl", world.mdp, world.feature_matrix, counts, **options)
    more = counts.copy()
    for demo in drives(world, 14, 6, seed=11):
        more.add(demo)
    warm = fit("lirl", world.mdp, world.feature_matrix, more, init=first, **options)
    if save:  # truth, learned reward, blocked cells, inducing states for the plot
        np.savez(save, truth=world.true_reward, reward=warm.reward, blocked=world.blocked,
                 inducing=warm.model.inducing_states)
    return {
        "cells": world.n_states, "visited": visited(counts), "rows": int(len(np.unique(
            world.feature_matrix[counts.state_action.sum(axis=(0, 2)) > 0], axis=0))),
        "mode": first.info["inducing_rows"], "m": first.info["inducing_points"],
        "fit_s": first.seconds, "evaluations": first.info["evaluations"],
        "fit_evd": score(world, first.reward), "warm_s": warm.seconds,
        "warm_m": warm.info["inducing_points"], "warm_evaluations": warm.info["evaluations"],
        "warm_evd": score(world, warm.reward), "zero_evd": score(world, np.zeros(world.n_states)),
        "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }


def section_maps(
    kinds: tuple[str, ...], n: int, options: dict, out: Path | None = None
) -> list[dict]:
    print(f"\n== core.mapgen {n}x{n} maps, seed 0, 210 good + 90 bad drives of 40 steps, then 20 "
          f"more (child process each; options {options or 'default'}) ==")
    print(f"{'kind':<8}{'visited':>8}{'rows':>6}{'mode':>9}{'m':>5}{'fit s':>7}{'ev.':>5}"
          f"{'warm s':>7}{'ev.':>4}{'peak GB':>8}{'EVD':>8}{'warm EVD':>9}{'zero EVD':>9}"
          "  verdict (60 s, 5 s, 2 GB)")
    rows = []
    saved = {}
    for kind in kinds:
        save = f"/tmp/bench_scale_{os.getpid()}_{kind}.npz" if out is not None else ""
        child = subprocess.run(
            [sys.executable, __file__, "--child-map", kind, str(n), json.dumps(options), save],
            capture_output=True, text=True, check=True,
        )
        r = json.loads(child.stdout.strip().splitlines()[-1])
        if save:
            saved[kind] = dict(np.load(save))
            os.remove(save)
        met = [r["fit_s"] <= TARGETS["fit"], r["warm_s"] <= TARGETS["warm"],
               r["peak_gb"] <= TARGETS["memory_gb"]]
        verdict = ", ".join("met" if ok else "MISSED" for ok in met)
        print(f"{kind:<8}{r['visited']:>8}{r['rows']:>6}{r['mode']:>9}{r['m']:>5}"
              f"{r['fit_s']:>7.1f}{r['evaluations']:>5}{r['warm_s']:>7.1f}"
              f"{r['warm_evaluations']:>4}{r['peak_gb']:>8.2f}{r['fit_evd']:>8.3f}"
              f"{r['warm_evd']:>9.3f}{r['zero_evd']:>9.3f}  {verdict}")
        rows.append({"kind": kind, **r})
    if out is not None:
        plot_maps(saved, n, out / "maps_reward.png")
    return rows


def plot_maps(saved: dict, n: int, path: Path) -> None:
    """Truth beside the warm refit's reward (blocked cells grey, inducing states dots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(saved), 2, figsize=(9, 4.2 * len(saved)), squeeze=False)
    for row, (kind, data) in enumerate(saved.items()):
        for col, key in enumerate(("truth", "reward")):
            image = np.ma.masked_where(data["blocked"], data[key]).reshape(n, n)
            axis = axes[row, col]
            shown = axis.imshow(image, origin="lower", cmap="viridis")
            figure.colorbar(shown, ax=axis, fraction=0.046)
            if key == "reward":
                ys, xs = np.divmod(data["inducing"], n)
                axis.plot(xs, ys, "r.", markersize=2)
            m = len(data["inducing"])
            axis.set_title(f"{kind}: true reward" if key == "truth"
                           else f"{kind}: LIRL warm refit, {m} inducing (red)")
            axis.set_facecolor("0.6")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    print(f"plot: {path}")


def section_maps_exact(n: int, n_drives: int, seeds: tuple[int, ...] = (0, 1, 2)) -> list[dict]:
    good = round(0.7 * n_drives)
    print(f"\n== core.mapgen {n}x{n}: pivoted selection against the exact model (every visited "
          f"state), {good} good + {n_drives - good} bad drives, seeds {seeds} ==")
    print(f"{'kind':<8}{'seed':>5}{'visited':>8}{'m':>5}{'s':>7}{'EVD':>8}{'exact m':>8}"
          f"{'exact s':>8}{'exact EVD':>10}{'zero EVD':>9}")
    rows = []
    for kind in ("terrain", "rooms"):
        for seed in seeds:
            world = generate_map(n, n, seed, kind=kind)
            counts = counts_of(world, drives(world, good, n_drives - good, seed=1))
            new = fit("lirl", world.mdp, world.feature_matrix, counts, inducing_rows="pivoted")
            exact = fit("lirl", world.mdp, world.feature_matrix, counts, inducing_rows="states")
            a, b = score(world, new.reward), score(world, exact.reward)
            zero = score(world, np.zeros(world.n_states))
            print(f"{kind:<8}{seed:>5}{visited(counts):>8}{new.info['inducing_points']:>5}"
                  f"{new.seconds:>7.1f}{a:>8.3f}{exact.info['inducing_points']:>8}"
                  f"{exact.seconds:>8.1f}{b:>10.3f}{zero:>9.3f}")
            rows.append({"kind": kind, "evd": a, "exact_evd": b, "zero_evd": zero})
        mine = [r for r in rows if r["kind"] == kind]
        a, b = np.mean([r["evd"] for r in mine]), np.mean([r["exact_evd"] for r in mine])
        print(f"{kind:<8} mean EVD: pivoted {a:.3f}, exact {b:.3f}, ratio {a / b:.2f}, zero "
              f"{np.mean([r['zero_evd'] for r in mine]):.3f}")
    return rows


def section_full(n: int) -> dict:
    print(f"== {n}x{n} map world, 210 good + 90 bad drives of 40 steps (child process) ==")
    out = subprocess.run(
        [sys.executable, __file__, "--child", str(n)], capture_output=True, text=True, check=True
    )
    r = json.loads(out.stdout.strip().splitlines()[-1])
    print(f"cells {r['cells']}, distinct feature rows {r['rows']}, visited {r['visited']}, "
          f"inducing points {r['m']}")
    for name, value, target, unit in (
        (f"full fit ({r['evaluations']} evaluations)", r["fit_s"], TARGETS["fit"], "s"),
        (f"warm refit +20 drives ({r['warm_evaluations']} ev.)", r["warm_s"], TARGETS["warm"], "s"),
        ("peak memory (ru_maxrss)", r["peak_gb"], TARGETS["memory_gb"], "GB"),
    ):
        verdict = "met" if value <= target else "MISSED"
        print(f"{name:<40}{value:>8.2f} {unit:<3} target {target:>5.1f} {unit:<3}"
              f"{value / target:>6.2f}x  {verdict}")
    print(f"EVD: full fit {r['fit_evd']:.4f}, warm refit {r['warm_evd']:.4f}")
    return r


def section_exact(sizes: tuple[int, ...], n_drives: int, seeds: tuple[int, ...] = (0, 1, 2)):
    good = round(0.7 * n_drives)
    print(f"\n== default (distinct rows) against the exact model (every visited state), "
          f"{good} good + {n_drives - good} bad drives, world seeds {seeds} ==")
    print(f"{'n':>5}{'seed':>5}{'visited':>8}{'m':>6}{'s':>8}{'EVD':>9}{'exact m':>8}"
          f"{'exact s':>9}{'exact EVD':>10}")
    rows = []
    for n in sizes:
        for seed in seeds:
            world = map_world(n, seed)
            counts = counts_of(world, drives(world, good, n_drives - good, seed=1))
            new = fit("lirl", world.mdp, world.feature_matrix, counts, inducing_rows="distinct")
            exact = fit("lirl", world.mdp, world.feature_matrix, counts, inducing_rows="states")
            a, b = score(world, new.reward), score(world, exact.reward)
            print(f"{n:>5}{seed:>5}{visited(counts):>8}{new.info['inducing_points']:>6}"
                  f"{new.seconds:>8.1f}{a:>9.4f}{exact.info['inducing_points']:>8}"
                  f"{exact.seconds:>9.1f}{b:>10.4f}")
            rows.append({"n": n, "evd": a, "exact_evd": b})
        mean_new = np.mean([r["evd"] for r in rows if r["n"] == n])
        mean_exact = np.mean([r["exact_evd"] for r in rows if r["n"] == n])
        print(f"{n:>5} mean EVD: default {mean_new:.4f}, exact {mean_exact:.4f}, "
              f"ratio {mean_new / mean_exact:.2f} (within 10%: at most 1.10; lower is better)")
    return rows


def section_objectworld(exact: bool) -> None:
    print("\n== 128x128 objectworld, C=2, seed 0, 256 demonstrations (30% negative, 8 steps) ==")
    world = ObjectWorld.generate(128, 2, 0)
    features = world.features("binary")
    demos = sample_demonstrations(world.mdp, world.true_reward, 179, 8, 1.0, rng=1)
    demos += sample_demonstrations(world.mdp, world.true_reward, 77, 8, -1.0, rng=2)
    counts = counts_of(world, demos)
    rows = len(np.unique(features[np.flatnonzero(counts.state_action.sum(axis=(0, 2)))], axis=0))
    print(f"visited {visited(counts)}, distinct visited feature rows {rows}")
    runs = [("default", {}), ("distinct rows", {"inducing_rows": "distinct"})]
    runs += [("exact (states)", {"inducing_rows": "states"})] if exact else []
    for name, options in runs:
        result = fit("lirl", world.mdp, features, counts, **options)
        value = evd(world.mdp, world.true_reward, result.reward)
        print(f"{name:<16}{result.info['inducing_rows']:>9}{result.seconds:>7.1f} s (target {TARGETS['objectworld']:.0f} s, "
              f"{result.seconds / TARGETS['objectworld']:.2f}x)  EVD {value:.4f}  "
              f"m {result.info['inducing_points']}  {result.info['evaluations']} evaluations")
    print(f"before the large-maps round (exact model, old solver): {BEFORE['objectworld_s']} s, "
          f"EVD {BEFORE['objectworld_evd']}")


class _Timed:
    """Wraps lirl's soft_log_likelihood to add up the time spent in it (the likelihood term)."""

    def __init__(self) -> None:
        self.inner = lirl_module.soft_log_likelihood
        self.seconds = 0.0

    def __call__(self, *args, **kwargs):
        started = time.perf_counter()
        try:
            return self.inner(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - started


def per_evaluation(world, counts, inducing_rows: str, repeats: int) -> dict:
    """ms per evaluation at nearby points (as an optimiser visits them), split by term."""
    rng = np.random.default_rng(0)
    distinct = inducing_rows == "distinct"
    inducing = select_inducing_states(
        counts, world.feature_matrix, np.random.default_rng(0), distinct=distinct
    )
    objective = LIRLObjective(world.mdp, world.feature_matrix, counts, inducing, 1.0, 1e-6)
    params = objective.initial_params(rng.uniform(0, 1, len(inducing)))
    objective(params)
    timer = _Timed()
    lirl_module.soft_log_likelihood = timer
    try:
        started = time.perf_counter()
        for _ in range(repeats):
            objective(params + rng.normal(scale=1e-2, size=params.shape))
        total = (time.perf_counter() - started) / repeats
    finally:
        lirl_module.soft_log_likelihood = timer.inner
    likelihood = timer.seconds / repeats
    return {"m": len(inducing), "ms": 1e3 * total, "likelihood_ms": 1e3 * likelihood,
            "gp_ms": 1e3 * (total - likelihood)}


def _print_cost(label: str, value: int, visited_cells: int, cost: dict, exact: dict | None) -> None:
    term = "likelihood" if cost["likelihood_ms"] >= cost["gp_ms"] else "GP algebra"
    line = (f"{label}{value:>8}{visited_cells:>8}{cost['m']:>6}{cost['ms']:>9.1f}"
            f"{cost['likelihood_ms']:>11.1f}{cost['gp_ms']:>8.1f}  {term:<11}")
    if exact is not None:
        ex_term = "likelihood" if exact["likelihood_ms"] >= exact["gp_ms"] else "GP algebra"
        line += (f"{exact['m']:>8}{exact['ms']:>10.1f}{exact['likelihood_ms']:>9.1f}"
                 f"{exact['gp_ms']:>9.1f}  {ex_term}")
    print(line)


def section_cost(sizes: tuple[int, ...], drive_counts: tuple[int, ...], exact_upto: int) -> dict:
    header = (f"{'m':>6}{'ms/eval':>9}{'lik. ms':>11}{'GP ms':>8}  {'dominates':<11}"
              f"{'exact m':>8}{'exact ms':>10}{'lik. ms':>9}{'GP ms':>9}  dominates")
    print("\n== cost per objective evaluation against cells (300 drives) ==")
    print(f"{'side':>5}{'cells':>8}{'visited':>8}{header}")
    by_cells = []
    for n in sizes:
        world = map_world(n)
        counts = counts_of(world, drives(world, 210, 90, seed=1))
        cost = per_evaluation(world, counts, "distinct", 5)
        exact = per_evaluation(world, counts, "states", 1) if n <= exact_upto else None
        _print_cost(f"{n:>5}", world.n_states, visited(counts), cost, exact)
        by_cells.append({"cells": world.n_states, "cost": cost, "exact": exact})
    print("\n== cost per objective evaluation against visited cells (200x200) ==")
    print(f"{'drives':>5}{'cells':>8}{'visited':>8}{header}")
    world = map_world(200)
    by_visited = []
    for n_drives in drive_counts:
        good = round(0.7 * n_drives)
        counts = counts_of(world, drives(world, good, n_drives - good, seed=1))
        cost = per_evaluation(world, counts, "distinct", 5)
        exact = per_evaluation(world, counts, "states", 1) if visited(counts) <= 2000 else None
        _print_cost(f"{n_drives:>5}", world.n_states, visited(counts), cost, exact)
        by_visited.append({"visited": visited(counts), "cost": cost, "exact": exact})
    print("(exact: every visited state an inducing point; measured up to "
          f"{exact_upto}x{exact_upto} and 2,000 visited cells)")
    return {"cells": by_cells, "visited": by_visited}


def plot(costs: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for axis, key, label in ((axes[0], "cells", "cells"), (axes[1], "visited", "visited cells")):
        rows = costs[key]
        x = [r[key] for r in rows]
        for part, style in (("ms", "o-"), ("likelihood_ms", "s--"), ("gp_ms", "^:")):
            axis.plot(x, [r["cost"][part] for r in rows], style, label=f"distinct rows: {part}")
        exact = [(r[key], r["exact"]["ms"]) for r in rows if r["exact"] is not None]
        if exact:
            axis.plot(*zip(*exact, strict=True), "kx-", label="exact (every visited state): ms")
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel(label)
        axis.set_ylabel("ms per objective evaluation")
        axis.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[0].set_title("against cells (300 drives)")
    axes[1].set_title("against visited cells (200x200)")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    print(f"\nplot: {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only, no exact fits")
    parser.add_argument("--compare-drives", type=int, default=50)
    parser.add_argument("--out", type=Path, default=None, help="folder for the plot")
    parser.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--child-map", nargs=4, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--only", choices=("maps", "maps-exact", "objectworld", "exact"),
                        default=None, help="run one section only")
    parser.add_argument("--map-options", default="{}", help="JSON fit options for section 5")
    args = parser.parse_args()
    if args.child is not None:
        print(json.dumps(child_fit(args.child)))
        return
    if args.child_map is not None:
        kind, n, options, save = args.child_map
        print(json.dumps(child_map(kind, int(n), 0, json.loads(options), save)))
        return
    map_options = json.loads(args.map_options)
    if args.only is not None:
        print(f"# bench/bench_scale.py --only {args.only}, {time.strftime('%Y-%m-%d %H:%M')}, "
              f"load {os.getloadavg()[0]:.2f}")
        {"maps": lambda: section_maps(("terrain", "rooms"), 200, map_options, args.out),
         "maps-exact": lambda: section_maps_exact(64, args.compare_drives),
         "objectworld": lambda: section_objectworld(exact=True),
         "exact": lambda: section_exact((64, 100), args.compare_drives)}[args.only]()
        return
    print(f"# bench/bench_scale.py{' --quick' if args.quick else ''}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, load {os.getloadavg()[0]:.2f}")
    if args.quick:
        section_full(64)
        costs = section_cost((64, 100), (50, 300), 64)
    else:
        section_full(200)
        section_exact((64, 100), args.compare_drives)
        section_objectworld(exact=True)
        section_maps(("terrain", "rooms"), 200, {}, args.out)
        section_maps_exact(64, args.compare_drives)
        costs = section_cost((64, 100, 128, 200, 256), (50, 150, 300, 600, 1200), 64)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        plot(costs, args.out / "cost_per_evaluation.png")


if __name__ == "__main__":
    main()
