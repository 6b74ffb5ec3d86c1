"""Estimated proficiencies: LIRL with fixed labels, LIRL estimating, GPIRL.

32x32 objectworld, C = 2, binary features, 8-step demonstrations, as Table II. Four
demonstrators each give N/4 demonstrations (nested prefixes of one seeded pool per demonstrator
and world: common random numbers across sizes and scenarios):

    (a) labels right:        true (1, 1, 1, -1),     labels (1, 1, 1, -1)
    (b) one label wrong:     true (1, 1, 1, -1),     labels (1, 1, 1, 1)
    (c) negatives unlabelled: true (1, 1, 1, -1),    labels (1, 1, 1, NaN)
    (d) partly proficient:   true (1, 1, 0.5, -0.5), labels (1, 1, 1, -1)

Rows: LIRL with the labels fixed (unlabelled demonstrations dropped), LIRL estimating
(estimate_proficiency, demonstrator ids), GPIRL on the demonstrations labelled +1. Fits that are
the same problem are run once: (c)'s fixed LIRL and GPIRL are (a)'s GPIRL (the +1 groups only),
(b)'s GPIRL is (b)'s fixed LIRL (one +1 group).

Usage: python bench/bench_proficiency.py [--sizes 20,40,80,160] [--worlds 16] [--jobs 2]
    [--out docs/results/proficiency] [--budget SECONDS]
Runs go to OUT/runs.csv as they finish (a rerun skips them; `flipped`: the groups
core.proficiency's flip_signs moved to the other side, `given_up`: the groups whose flip run
its screen stopped early); OUT/README-table.md and
OUT/proficiency.png summarise whatever is complete. Worlds run in order, every size of world r
before world r + 1, so a stopped run leaves whole worlds.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from functools import lru_cache
from pathlib import Path

import numpy as np

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.engine.demos import Demonstration
from lirl_ros.core.engine.evd import expected_value_difference

SIZES = (20, 40, 80, 160)
TRUE = {"a": (1, 1, 1, -1), "b": (1, 1, 1, -1), "c": (1, 1, 1, -1), "d": (1, 1, 0.5, -0.5)}
LABELS = {"a": (1, 1, 1, -1), "b": (1, 1, 1, 1), "c": (1, 1, 1, math.nan), "d": (1, 1, 1, -1)}
SCENARIOS = {
    "a": "labels right",
    "b": "one demonstrator in four labelled +1 while it is -1",
    "c": "the negative demonstrations unlabelled",
    "d": "true 0.5 and -0.5 labelled +1 and -1",
}
#: The fits run: (scenario, kind); kind fixed | estimating | gpirl.
FITS = (("a", "fixed"), ("a", "estimating"), ("a", "gpirl"), ("b", "fixed"),
        ("b", "estimating"), ("c", "estimating"), ("d", "fixed"), ("d", "estimating"),
        ("d", "gpirl"))
#: Table cells that reuse another fit: (scenario, row) -> (scenario, kind).
SAME_FIT = {("c", "fixed"): ("a", "gpirl"), ("c", "gpirl"): ("a", "gpirl"),
            ("b", "gpirl"): ("b", "fixed")}
ROWS = (("fixed", "LIRL, labels fixed"), ("estimating", "LIRL, estimating"),
        ("gpirl", "GPIRL (labelled +1)"))
FIELDS = ("scenario", "kind", "size", "seed", "evd", "seconds", "iterations", "proficiency_mae",
          "estimates", "flipped", "given_up")


@lru_cache(maxsize=4)
def world_of(seed: int) -> tuple[ObjectWorld, np.ndarray]:
    world = ObjectWorld.generate(32, 2, seed)
    return world, world.features("binary")


@lru_cache(maxsize=32)
def pool(seed: int, demonstrator: int, proficiency: float, size: int) -> tuple:
    """A seeded pool of one demonstrator's demonstrations; a size takes its prefix."""
    world, _ = world_of(seed)
    stream = 5000 + 16 * seed + 4 * demonstrator + (1 if proficiency != 1 else 0)
    return tuple(sample_demonstrations(world.mdp, world.true_reward, size, 8, proficiency, stream))


def demonstrations(scenario: str, size: int, seed: int) -> list[Demonstration]:
    """The scenario's N demonstrations, each labelled and carrying its demonstrator id."""
    demos = []
    for d, (true, label) in enumerate(zip(TRUE[scenario], LABELS[scenario])):
        for demo in pool(seed, d, float(true), max(SIZES))[: size // 4]:
            if math.isnan(label):
                demos.append(Demonstration.unlabelled(demo.states, demo.actions, d))
            else:
                demos.append(Demonstration(demo.states, demo.actions, label, d))
    return demos


def run_one(scenario: str, kind: str, size: int, seed: int) -> dict:
    """One fit and its EVD (and, estimating, the proficiency error): a CSV record."""
    world, features = world_of(seed)
    demos = demonstrations(scenario, size, seed)
    if kind == "fixed":
        demos = [d for d in demos if d.labelled]
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)
    algorithm = "gpirl" if kind == "gpirl" else "lirl"
    options = {"estimate_proficiency": True} if kind == "estimating" else {}
    started = time.perf_counter()
    result = fit(algorithm, world.mdp, features, counts, seed=seed, **options)
    seconds = time.perf_counter() - started
    estimates = result.info.get("proficiency_estimates", {})
    errors = [abs(estimates[str(d)]["estimated"] - true)
              for d, true in enumerate(TRUE[scenario]) if str(d) in estimates]
    return {
        "scenario": scenario, "kind": kind, "size": size, "seed": seed,
        "evd": expected_value_difference(world.mdp, world.true_reward, result.reward).hard,
        "seconds": round(seconds, 3), "iterations": result.iterations,
        "proficiency_mae": float(np.mean(errors)) if errors else "",
        "estimates": json.dumps({k: round(v["estimated"], 4) for k, v in estimates.items()}),
        "flipped": json.dumps(result.info.get("proficiency_groups_flipped", [])),
        "given_up": json.dumps(result.info.get("proficiency_flips_given_up", [])),
    }


def _job(args: tuple) -> dict:
    return run_one(*args)


def read_runs(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def run(sizes: list[int], seeds: list[int], out: Path, jobs: int, budget: float) -> None:
    """Every fit not yet in out/runs.csv, in a pool of `jobs`, until done or past budget."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "runs.csv"
    done = {(r["scenario"], r["kind"], int(r["size"]), int(r["seed"])) for r in read_runs(path)}
    todo = [(s, k, n, r) for r in seeds for n in sizes for s, k in FITS
            if (s, k, n, r) not in done]
    started, finished = time.time(), 0
    new = not path.exists()
    with path.open("a", newline="") as handle, ProcessPoolExecutor(jobs) as executor:
        writer = csv.DictWriter(handle, FIELDS)
        if new:
            writer.writeheader()
        queue, running = list(todo), set()
        while queue or running:
            while queue and len(running) < jobs and time.time() - started < budget:
                running.add(executor.submit(_job, queue.pop(0)))
            if not running:
                break
            complete, running = wait(running, return_when=FIRST_COMPLETED)
            for future in complete:
                record = future.result()
                writer.writerow(record)
                handle.flush()
                finished += 1
                elapsed = time.time() - started
                print(f"[{finished}/{len(todo)}] {record['scenario']} {record['kind']} "
                      f"N={record['size']} world {record['seed']}: EVD {record['evd']:.3f}, "
                      f"{record['seconds']:.1f} s; {elapsed:.0f} s elapsed", flush=True)
    if queue:
        print(f"budget reached: {len(queue)} fits not run (rerun to continue)", flush=True)


def cells(runs: list[dict]) -> dict:
    """(scenario, row, size) -> list of (seed, evd, seconds, mae) over worlds with all 9 fits."""
    by_key = {(r["scenario"], r["kind"], int(r["size"]), int(r["seed"])): r for r in runs}
    table: dict = {}
    for size in sorted({int(r["size"]) for r in runs}):
        seeds = sorted({int(r["seed"]) for r in runs})
        whole = [r for r in seeds if all((s, k, size, r) in by_key for s, k in FITS)]
        for scenario in TRUE:
            for row, _ in ROWS:
                source = SAME_FIT.get((scenario, row), (scenario, row))
                values = []
                for seed in whole:
                    rec = by_key[(*source, size, seed)]
                    mae = rec["proficiency_mae"]
                    values.append((seed, float(rec["evd"]), float(rec["seconds"]),
                                   float(mae) if mae else math.nan))
                table[(scenario, row, size)] = values
    return table


def summarise(out: Path) -> str:
    """The markdown tables (mean EVD, fit seconds, proficiency MAE) and the targets' verdicts."""
    runs = read_runs(out / "runs.csv")
    table = cells(runs)
    flipped = {(r["scenario"], int(r["size"]), int(r["seed"])): json.loads(r.get("flipped") or "[]")
               != [] for r in runs if r["kind"] == "estimating"}
    negative = {(r["scenario"], int(r["size"]), int(r["seed"])): json.loads(r["estimates"])
                .get("3", 0.0) < 0 for r in runs if r["kind"] == "estimating"}
    sizes = sorted({k[2] for k in table if table[k]})  # sizes with a whole world
    lines = []
    for scenario, title in SCENARIOS.items():
        worlds = [len(table[(scenario, "fixed", n)]) for n in sizes]
        lines += [f"### ({scenario}) {title}", "",
                  "worlds per size: " + ", ".join(f"{n}: {w}" for n, w in zip(sizes, worlds)), "",
                  "| row | " + " | ".join(f"N = {n}" for n in sizes) + " |",
                  "|---|" + "---|" * len(sizes)]
        for row, label in ROWS:
            evd = [np.mean([v[1] for v in table[(scenario, row, n)]]) for n in sizes]
            lines.append(f"| {label}: mean EVD | " + " | ".join(f"{e:.3f}" for e in evd) + " |")
        for row, label in ROWS[:2]:
            secs = [np.mean([v[2] for v in table[(scenario, row, n)]]) for n in sizes]
            lines.append(f"| {label}: mean s | " + " | ".join(f"{s:.1f}" for s in secs) + " |")
        mae = [np.mean([v[3] for v in table[(scenario, "estimating", n)]]) for n in sizes]
        lines.append("| estimated proficiency MAE | " + " | ".join(f"{m:.3f}" for m in mae) + " |")
        moved = [sum(flipped.get((scenario, n, v[0]), False)
                     for v in table[(scenario, "estimating", n)]) for n in sizes]
        lines.append("| estimating fits with a group flipped | "
                     + " | ".join(f"{m} of {w}" for m, w in zip(moved, worlds)) + " |")
        if scenario in "bc":  # demonstrator 3 is -1, labelled +1 or not at all
            found = [sum(negative.get((scenario, n, v[0]), False)
                         for v in table[(scenario, "estimating", n)]) for n in sizes]
            lines.append("| demonstrator 3 estimated negative | "
                         + " | ".join(f"{m} of {w}" for m, w in zip(found, worlds)) + " |")
        lines.append("")
    lines += ["### Targets", ""]
    for n in sizes:
        right = np.mean([v[1] for v in table[("a", "fixed", n)]])
        for scenario in "bc":
            est = np.mean([v[1] for v in table[(scenario, "estimating", n)]])
            fixed = np.mean([v[1] for v in table[(scenario, "fixed", n)]])
            ok = est <= 1.2 * right and est < fixed
            lines.append(f"- ({scenario}) N = {n}: estimating {est:.3f} against right labels "
                         f"{right:.3f} (ratio {est / right:.2f}, target <= 1.2) and fixed labels "
                         f"{fixed:.3f}: {'met' if ok else 'missed'}")
        est = np.mean([v[1] for v in table[("a", "estimating", n)]])
        t_est = np.mean([v[2] for v in table[("a", "estimating", n)]])
        t_fix = np.mean([v[2] for v in table[("a", "fixed", n)]])
        paired = [e[2] / f[2] for e, f in zip(table[("a", "estimating", n)],
                                              table[("a", "fixed", n)])]
        ok = est <= 1.1 * right and t_est <= 1.5 * t_fix
        lines.append(f"- (a) N = {n}: EVD {est:.3f} against {right:.3f} (ratio {est / right:.2f}, "
                     f"target <= 1.1), time {t_est:.1f} s against {t_fix:.1f} s (ratio "
                     f"{t_est / t_fix:.2f}, target <= 1.5; per world median "
                     f"{np.median(paired):.2f}, range {min(paired):.2f}-{max(paired):.2f}): "
                     f"{'met' if ok else 'missed'}")
    text = "\n".join(lines) + "\n"
    (out / "README-table.md").write_text(text)
    plot(table, sizes, out / "proficiency.png")
    return text


def plot(table: dict, sizes: list[int], path: Path) -> None:
    """Mean EVD against N per scenario (three rows) and the estimates' MAE."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 5, figsize=(20, 4))
    for axis, (scenario, title) in zip(axes, SCENARIOS.items()):
        for row, label in ROWS:
            axis.plot(sizes, [np.mean([v[1] for v in table[(scenario, row, n)]]) for n in sizes],
                      marker="o", label=label)
        axis.set(xscale="log", yscale="log", xlabel="demonstrations", ylabel="mean EVD",
                 title=f"({scenario}) {title}"[:48])
        axis.set_xticks(sizes, [str(n) for n in sizes])
        axis.minorticks_off()
    axes[0].legend(fontsize=8)
    for scenario in SCENARIOS:
        axes[4].plot(sizes, [np.nanmean([v[3] for v in table[(scenario, "estimating", n)]])
                             for n in sizes], marker="o", label=f"({scenario})")
    axes[4].set(xscale="log", xlabel="demonstrations", ylabel="mean |l estimated - l true|",
                title="estimated proficiency error")
    axes[4].set_xticks(sizes, [str(n) for n in sizes])
    axes[4].minorticks_off()
    axes[4].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)))
    parser.add_argument("--worlds", type=int, default=16)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--budget", type=float, default=math.inf, help="seconds to keep starting")
    parser.add_argument("--out", type=Path, default=Path("docs/results/proficiency"))
    parser.add_argument("--summary-only", action="store_true")
    args = parser.parse_args(argv)
    sizes = [int(n) for n in args.sizes.split(",")]
    if not args.summary_only:
        run(sizes, list(range(args.worlds)), args.out, args.jobs, args.budget)
    print(summarise(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
