"""`lirl bench active`: the active-request loop without DDS, on the learner's own core path.

Each run is (world, policy). An OnlineLearner (the class the learner node drives) receives
demonstrations as messages and refits when its refit policy says (every `refit_every`
demonstrations, no early refits) and after the last one: the first block comes from uniform
starts, every later block starts at the cells a core.requests.RequestPlanner asked for after the
last refit (the demonstrator's answer: sample_demonstrations from a start concentrated on each
cell), until `max_demos`. The proficiencies (a `negative_fraction` of -1) and the first block are the
same for every policy of a world (common random numbers), so the curves differ only by where
the demonstrations started. Rows go to a CSV as they finish (resumable); the summary is a
markdown table of mean EVD with 95% bands and a plot of EVD against demonstrations.
"""

from __future__ import annotations

import csv
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.core import ObjectWorld, World, sample_demonstrations
from lirl_ros.core.engine.demos import Demonstration, demonstrator_policy
from lirl_ros.core.io.messages import ReceivedDemonstration
from lirl_ros.core.online.config import learner_config
from lirl_ros.core.online.learner import OnlineLearner
from lirl_ros.core.online.requests import DEFAULT_SPREAD, POLICIES, RequestPlanner
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapinput import quantised
from lirl_ros.core.worlds.world import start_distribution

__all__ = ["BENCH_POLICIES", "ActiveConfig", "make_world", "policy_options", "run_active",
           "run_loop", "summarise", "write_markdown", "write_plot"]

CSV_FIELDS = ("world", "seed", "policy", "demonstrations", "evd", "evd_soft", "refit_seconds",
              "request_seconds", "ok")
#: Seed offset of the demonstration streams (apart from the world seeds).
STREAM_OFFSET = 7919
#: The share of uniform starts in a "<policy>+random" plan (core.requests' random_share).
MIXED_SHARE = 0.5
#: The bench's policies: core's, and visit with MIXED_SHARE of its requests uniform.
BENCH_POLICIES = (*POLICIES, "visit+random")


def policy_options(label: str) -> tuple[str, float]:
    """(core policy, random_share) of a bench policy label."""
    if label not in BENCH_POLICIES:
        raise ValueError(f"bench policies are {BENCH_POLICIES}, got {label!r}")
    base, mixed, _ = label.partition("+")
    return base, MIXED_SHARE if mixed else 0.0


@dataclass(frozen=True)
class ActiveConfig:
    """One bench: the world kind and size, the demonstrations and the request policy's knobs."""

    world: str = "objectworld"  # or "map"
    size: int = 32
    colors: int = 2
    map_kind: str = "rooms"
    negative_fraction: float = 0.3
    length: int = 8
    refit_every: int = 4  # demonstrations per block = requests per refit
    max_demos: int = 80
    spread: int = DEFAULT_SPREAD
    horizon: int = 0
    options: dict[str, Any] = field(default_factory=dict)


def make_world(config: ActiveConfig, seed: int) -> World:
    """The bench's world for a seed: an objectworld, or a generated map as map_sim sends it."""
    if config.world == "map":
        return quantised(generate_map(config.size, config.size, seed, config.map_kind))
    return ObjectWorld.generate(config.size, config.colors, seed)


def _proficiencies(config: ActiveConfig, seed: int) -> np.ndarray:
    """Each demonstration's proficiency: a seeded negative_fraction of them -1."""
    n = config.max_demos
    negatives = int(round(config.negative_fraction * n))
    labels = np.ones(n)
    labels[np.random.default_rng(STREAM_OFFSET + seed).permutation(n)[:negatives]] = -1.0
    return labels


def run_loop(
    world: World, policy: str, config: ActiveConfig, seed: int,
    on_refit: Callable[[dict[str, Any]], None] | None = None,
    on_demonstration: Callable[[Demonstration], None] | None = None,
) -> list[dict[str, Any]]:
    """One run of a bench policy (BENCH_POLICIES): rows of (demonstrations, EVD, refit and
    request seconds) after every refit; on_demonstration sees each demonstration as it is
    given (bench/active_coverage.py)."""
    learner = OnlineLearner(learner_config(algorithm="lirl", seed=seed, options=config.options,
                                           refit_every_n=config.refit_every,
                                           early_refits=False))
    learner.set_world(world)
    truth = np.asarray(world.true_reward, dtype=np.float64)
    mdp = world.mdp
    labels = _proficiencies(config, seed)
    policies = {p: demonstrator_policy(mdp, truth, p) for p in np.unique(labels)}
    first = np.random.default_rng(STREAM_OFFSET + 1 + seed)  # the first block, every policy
    stream = np.random.default_rng([STREAM_OFFSET + 2 + seed, BENCH_POLICIES.index(policy)])
    base, random_share = policy_options(policy)
    uniform = start_distribution(world)
    planner = RequestPlanner(world)  # the node keeps one per world too: warm request solves
    requested: np.ndarray | None = None
    rows: list[dict[str, Any]] = []
    since_refit = 0  # demonstrations since the last refit: which requested cell is next
    for given in range(1, config.max_demos + 1):
        proficiency = float(labels[given - 1])
        if requested is None or len(requested) == 0:
            start, rng = uniform, first
        else:
            start = np.zeros(world.n_states)
            start[requested[since_refit % len(requested)]] = 1.0
            rng = stream
        demo = sample_demonstrations(mdp, truth, 1, config.length, proficiency, rng,
                                     start=start, policy=policies[proficiency])[0]
        arrival = learner.receive("demonstration", ReceivedDemonstration(
            demo.states, demo.actions, proficiency, world.world_id, "bench", given))
        if on_demonstration is not None:
            on_demonstration(demo)
        since_refit += 1
        if not (arrival.due or given == config.max_demos):  # the last block is refitted too
            continue
        refit = learner.refit()
        report, since_refit = refit.report, 0
        began = time.perf_counter()
        plan = planner.plan(refit.reward, refit.variance, config.refit_every, base,
                            spread=config.spread, horizon=config.horizon,
                            seed=seed * 1000 + given, random_share=random_share)
        request_seconds = time.perf_counter() - began
        requested = plan.cells
        row = {"world": world.world_id, "seed": seed, "policy": policy, "demonstrations": given,
               "evd": report.evd, "evd_soft": report.evd_soft, "refit_seconds": report.seconds,
               "request_seconds": request_seconds, "ok": report.ok}
        rows.append(row)
        if on_refit is not None:
            on_refit(row)
    return rows


def _run(config: ActiveConfig, seed: int, policy: str) -> list[dict[str, Any]]:
    return run_loop(make_world(config, seed), policy, config, seed)


def read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    with path.open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    for row in rows:
        row["seed"], row["demonstrations"] = int(row["seed"]), int(row["demonstrations"])
        for key in ("evd", "evd_soft", "refit_seconds", "request_seconds"):
            row[key] = float(row[key])
    return rows


def run_active(
    config: ActiveConfig, seeds: Iterable[int], policies: Iterable[str], csv_path: Path,
    workers: int = 2, progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Every (seed, policy) not yet in the CSV, in a process pool; returns all rows."""
    done = {(r["seed"], r["policy"]) for r in read_rows(csv_path)}
    todo = [(s, p) for s in seeds for p in policies if (s, p) not in done]
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    new_file = not csv_path.exists()
    with csv_path.open("a", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS)
        if new_file:
            writer.writeheader()
        with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = [pool.submit(_run, config, s, p) for s, p in todo]
            for finished, future in enumerate(as_completed(futures), 1):
                for row in future.result():
                    writer.writerow({k: row[k] for k in CSV_FIELDS})
                handle.flush()
                if progress is not None:
                    progress(finished, len(todo))
    return read_rows(csv_path)


def complete(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of worlds every policy finished (a stopped bench leaves some half done)."""
    policies = {r["policy"] for r in rows}
    runs: dict[int, set[str]] = defaultdict(set)
    for r in rows:
        runs[r["seed"]].add(r["policy"])
    return [r for r in rows if runs[r["seed"]] == policies]


def _evd_by_point(rows: list[dict[str, Any]]) -> list[tuple[str, int, np.ndarray]]:
    """(policy, demonstrations, the EVDs of every run there), sorted."""
    groups: dict[tuple[str, int], list[float]] = defaultdict(list)
    for row in rows:
        groups[(row["policy"], row["demonstrations"])].append(row["evd"])
    return [(p, n, np.asarray(v, dtype=np.float64)) for (p, n), v in sorted(groups.items())]


def summarise(rows: list[dict[str, Any]]) -> dict[str, dict[int, tuple[float, float, int]]]:
    """policy -> demonstrations -> (mean EVD, 95% half-width, runs)."""
    out: dict[str, dict[int, tuple[float, float, int]]] = defaultdict(dict)
    for policy, n, v in _evd_by_point(rows):
        half = 1.96 * v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else math.nan
        out[policy][n] = (float(v.mean()), float(half), len(v))
    return dict(out)


def median_curves(rows: list[dict[str, Any]]) -> dict[str, dict[int, tuple[float, float, int]]]:
    """policy -> demonstrations -> (median EVD over worlds, nan, runs): summarise's shape."""
    out: dict[str, dict[int, tuple[float, float, int]]] = defaultdict(dict)
    for policy, n, v in _evd_by_point(rows):
        out[policy][n] = (float(np.median(v)), math.nan, len(v))
    return dict(out)


def demonstrations_to_reach(curve: dict[int, tuple[float, float, int]], target: float) -> int | None:
    """The fewest demonstrations whose curve value (mean or median) is at or below target
    (None: never)."""
    for n in sorted(curve):
        if curve[n][0] <= target:
            return n
    return None


def write_markdown(rows: list[dict[str, Any]], path: Path, config: ActiveConfig,
                   command: str, reference: int = 40) -> str:
    """The table of mean EVD (95% band) per policy and demonstrations, the target check and
    the request's cost against the refit's."""
    rows = complete(rows)
    table = summarise(rows)
    policies = sorted(table)
    sizes = sorted({n for curve in table.values() for n in curve})
    lines = [f"# Active demonstration requests ({config.world}, {config.size}x{config.size})",
             "", f"`{command}`", "", f"Config: `{asdict(config)}`", "",
             f"Worlds (seeds) every policy finished: {sorted({r['seed'] for r in rows})}", "",
             "Mean EVD (95% band over worlds, runs in brackets) against demonstrations:", "",
             "| demonstrations | " + " | ".join(policies) + " |",
             "|---" * (len(policies) + 1) + "|"]
    for n in sizes:
        cells = []
        for p in policies:
            mean, half, runs = table[p].get(n, (math.nan, math.nan, 0))
            cells.append(f"{mean:.3g} ± {half:.2g} ({runs})")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    lines.append("")
    if "random" in table and reference in table["random"]:
        target = table["random"][reference][0]
        lines.append(f"Random starts at {reference} demonstrations: mean EVD {target:.3g}.")
        for p in policies:
            reach = demonstrations_to_reach(table[p], target)
            lines.append(f"- {p} reaches it at: {reach if reach is not None else 'never'}"
                         f"{' (target: at most ' + str(reference // 2) + ')' if p != 'random' else ''}")
        lines.append("")
        medians = median_curves(rows)
        target = medians["random"][reference][0]
        lines.append(f"By the median over worlds (a few worlds weigh heavily in the means), "
                     f"random's at {reference} is {target:.3g}; each policy's median reaches it at: "
                     + ", ".join(f"{p} {demonstrations_to_reach(medians[p], target) or 'never'}"
                                 for p in policies) + ".")
        lines.append("")
    for p in policies:
        these = [r for r in rows if r["policy"] == p]
        refit = np.array([r["refit_seconds"] for r in these])
        request = np.array([r["request_seconds"] for r in these])
        if len(these):
            share = request / np.maximum(refit, 1e-12)
            lines.append(f"- {p}: request {1000 * request.mean():.2f} ms mean per refit, "
                         f"refit {refit.mean():.2f} s mean; request/refit median "
                         f"{100 * np.median(share):.2f}%, max {100 * share.max():.2f}%")
    text = "\n".join(lines) + "\n"
    path.write_text(text, encoding="utf-8")
    return text


def write_plot(rows: list[dict[str, Any]], path: Path, title: str) -> Path:
    """EVD against demonstrations per policy, with 95% bands."""
    from lirl_ros.runs import plots

    return plots.save(plots.plot_evd_bands(summarise(complete(rows)), title), path)
