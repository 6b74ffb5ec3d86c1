"""The paper's Table II sweep: 32x32 objectworld, C = 2, binary features, 8-step demonstrations.

Each run is (row, sample size, world seed). A row is an algorithm with, for the methods that use
negative demonstrations (lirl, sal, smmp), the fraction of negatives among the N
demonstrations; methods that use only positives get N positive demonstrations, as in the paper.
For every world the demonstrations are prefixes of one seeded pool of positives and one of
negatives, so sample sizes are nested and every row sees the same positives (common random
numbers). World r uses seed r - 1 as in the toolkit (seeds 0..7 here).

Runs go to a CSV as they finish; a rerun skips finished runs (resumable). They run in a process
pool (the default), or with ``cluster`` on an existing Dask distributed cluster (``completed``:
the same jobs, CSV, progress and resume; other sweeps can use it too). The summary is a
markdown table of means in the paper's layout beside the paper's numbers and a PNG like the
paper's Figure 3.
"""

from __future__ import annotations

import csv
import time
from collections import defaultdict
from collections.abc import Callable, Generator, Iterable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.engine.evd import expected_value_difference

__all__ = [
    "CLUSTER_TIMEOUT",
    "PAPER_TABLE",
    "SAMPLE_SIZES",
    "ClusterError",
    "Row",
    "completed",
    "parse_rows",
    "run_sweep",
    "summarise",
    "write_markdown",
    "plot_figure3",
]

SAMPLE_SIZES = (10, 20, 40, 80, 160, 320, 640)
WORLD_SIZE, N_COLORS, LENGTH = 32, 2, 8
POOL_SEED_OFFSET = 1000
#: Seconds to reach a Dask scheduler before a cluster sweep gives up.
CLUSTER_TIMEOUT = 30.0

#: Table II of the paper (mean EVD over 8 worlds), row label -> values at SAMPLE_SIZES.
PAPER_TABLE: dict[str, tuple[float, ...]] = {
    "LIRL (10%)": (0.42, 0.3, 0.20, 0.24, 0.12, 0.16, 0.11),
    "LIRL (30%)": (0.48, 0.34, 0.32, 0.19, 0.12, 0.15, 0.08),
    "LIRL (50%)": (0.79, 0.36, 0.17, 0.43, 0.23, 0.08, 0.13),
    "SMMP (10%)": (39.62, 18.53, 18.60, 19.79, 17.45, 18.34, 16.76),
    "SMMP (30%)": (24.35, 18.51, 16.50, 17.51, 17.04, 17.25, 16.57),
    "SMMP (50%)": (19.59, 14.09, 17.86, 17.68, 16.91, 16.88, 16.68),
    "SAL (10%)": (33.00, 30.69, 34.28, 22.62, 32.86, 25.79, 26.95),
    "SAL (30%)": (35.61, 28.17, 30.10, 23.70, 24.61, 24.01, 25.04),
    "SAL (50%)": (32.49, 31.40, 30.08, 24.04, 25.38, 28.73, 26.54),
    "BIRL": (14.72, 15.37, 15.25, 13.26, 12.52, 12.48, 12.91),
    "GPIRL": (0.66, 0.50, 0.45, 0.29, 0.18, 0.17, 0.08),
    "BNP-FIRL": (10.76, 10.43, 9.99, 9.74, 10.19, 10.17, 10.27),
    "MaxEnt": (18.33, 15.76, 15.68, 14.29, 13.79, 13.50, 13.70),
    "MMP": (33.72, 34.20, 33.15, 32.61, 32.57, 32.92, 32.63),
    "AL": (32.20, 32.69, 34.16, 31.63, 31.17, 32.70, 33.18),
}
DISPLAY_NAMES = {
    "lirl": "LIRL", "smmp": "SMMP", "sal": "SAL", "birl": "BIRL", "gpirl": "GPIRL",
    "bnpfirl": "BNP-FIRL", "maxent": "MaxEnt", "mmp": "MMP", "al": "AL",
}
USES_NEGATIVES = {"lirl", "sal", "smmp"}
DEFAULT_ROWS = (
    "lirl:0.1", "lirl:0.3", "lirl:0.5", "smmp:0.1", "smmp:0.3", "smmp:0.5",
    "sal:0.1", "sal:0.3", "sal:0.5", "birl", "gpirl", "bnpfirl", "maxent", "mmp", "al",
)
CSV_FIELDS = (
    "row", "algorithm", "negative_fraction", "sample_size", "seed", "positives", "negatives",
    "evd", "evd_soft", "seconds", "iterations", "inducing_points", "converged",
)


@dataclass(frozen=True, order=True)
class Row:
    """One row of Table II: an algorithm and its share of negative demonstrations."""

    algorithm: str
    negative_fraction: float = 0.0

    @property
    def key(self) -> str:
        if self.algorithm in USES_NEGATIVES:
            return f"{self.algorithm}:{self.negative_fraction:g}"
        return self.algorithm

    @property
    def label(self) -> str:
        name = DISPLAY_NAMES.get(self.algorithm, self.algorithm)
        if self.algorithm in USES_NEGATIVES:
            return f"{name} ({round(100 * self.negative_fraction)}%)"
        return name

    def split(self, sample_size: int) -> tuple[int, int]:
        """(positives, negatives) among sample_size demonstrations."""
        negatives = (
            round(self.negative_fraction * sample_size) if self.algorithm in USES_NEGATIVES else 0
        )
        return sample_size - negatives, negatives


def parse_rows(specs: Iterable[str]) -> list[Row]:
    """'lirl:0.3' -> Row('lirl', 0.3); 'gpirl' -> Row('gpirl'). 'lirl' alone means 30%."""
    rows = []
    for spec in specs:
        name, _, fraction = spec.strip().partition(":")
        if not name:
            continue
        if name in USES_NEGATIVES:
            value = float(fraction) if fraction else 0.3
            if not 0.0 <= value < 1.0:
                raise ValueError(f"negative fraction of {spec!r} must lie in [0, 1)")
            rows.append(Row(name, value))
        else:
            if fraction:
                raise ValueError(f"{name} uses no negative demonstrations; drop ':{fraction}'")
            rows.append(Row(name))
    return rows


@lru_cache(maxsize=16)
def _world(seed: int) -> tuple[ObjectWorld, np.ndarray]:
    world = ObjectWorld.generate(WORLD_SIZE, N_COLORS, seed)
    return world, world.features("binary")


@lru_cache(maxsize=64)
def _pool(seed: int, proficiency: float, size: int) -> tuple:
    """A seeded pool of demonstrations; runs take prefixes of it."""
    world, _ = _world(seed)
    stream = POOL_SEED_OFFSET + 2 * seed + (0 if proficiency > 0 else 1)
    return tuple(
        sample_demonstrations(world.mdp, world.true_reward, size, LENGTH, proficiency, stream)
    )


def run_one(row: Row, sample_size: int, seed: int, max_size: int, options: dict) -> dict:
    """One fit and its EVD: a CSV record."""
    world, features = _world(seed)
    positives, negatives = row.split(sample_size)
    demos = list(_pool(seed, 1.0, max_size)[:positives])
    demos += list(_pool(seed, -1.0, max_size)[:negatives])
    counts = DemonstrationCounts.from_demonstrations(
        demos, world.n_states, world.mdp.n_actions, world.mdp.discount
    )
    started = time.perf_counter()
    result = fit(
        row.algorithm, world.mdp, features, counts, seed=seed, **options.get(row.algorithm, {})
    )
    seconds = time.perf_counter() - started
    value = expected_value_difference(world.mdp, world.true_reward, result.reward)
    return {
        "row": row.key,
        "algorithm": row.algorithm,
        "negative_fraction": row.negative_fraction,
        "sample_size": sample_size,
        "seed": seed,
        "positives": positives,
        "negatives": negatives,
        "evd": value.hard,
        "evd_soft": value.soft,
        "seconds": seconds,
        "iterations": result.iterations,
        "inducing_points": result.info.get("inducing_points", ""),
        "converged": result.converged,
    }


def _job(args: tuple) -> dict:
    return run_one(*args)


class ClusterError(RuntimeError):
    """The Dask scheduler at the given address could not be reached."""


def completed(
    job: Callable[[Any], dict], jobs: Sequence[Any], workers: int = 2, cluster: str | None = None
) -> Generator[dict, None, None]:
    """job(j) for each of `jobs`, yielded as they finish: here (workers <= 1), in a process pool
    of `workers`, or with `cluster` on the Dask distributed scheduler at that address (its
    workers import `job` by name, so they need the same lirl_ros; `workers` is then unused).
    Jobs start in their order on every engine."""
    if cluster is not None:
        yield from _on_cluster(job, jobs, cluster)
    elif workers <= 1:
        yield from map(job, jobs)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for future in as_completed([pool.submit(job, j) for j in jobs]):
                yield future.result()


def _on_cluster(job: Callable[[Any], dict], jobs: Sequence[Any], address: str) -> Iterator[dict]:
    """The jobs as tasks of an existing Dask cluster; unfinished ones cancelled on the way out
    (an interrupted sweep), the cluster itself left running."""
    from distributed import Client
    from distributed import as_completed as as_finished

    try:
        client = Client(address, timeout=CLUSTER_TIMEOUT, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(f"cannot reach the Dask scheduler at {address}: {error}") from error
    with client:
        futures = client.map(job, list(jobs), pure=False)
        try:
            for future in as_finished(futures, loop=client.loop):
                yield future.result()
        finally:
            client.cancel(futures)


def read_results(path: Path) -> list[dict]:
    """Finished runs of an earlier (possibly interrupted) sweep."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def run_sweep(
    rows: list[Row],
    sizes: Iterable[int],
    seeds: Iterable[int],
    csv_path: Path,
    workers: int = 2,
    options: dict | None = None,
    progress: Callable[[int], object] | None = None,
    cluster: str | None = None,
) -> list[dict]:
    """Run every (row, size, seed) not yet in csv_path, appending each result as it finishes
    (on the Dask scheduler at `cluster` if given, else in a pool of `workers` processes)."""
    sizes, seeds = list(sizes), list(seeds)
    options = options or {}
    done = {(r["row"], int(r["sample_size"]), int(r["seed"])) for r in read_results(csv_path)}
    max_size = max(SAMPLE_SIZES + tuple(sizes))
    todo = [
        (row, size, seed, max_size, options)
        for row in rows
        for size in sizes
        for seed in seeds
        if (row.key, size, seed) not in done
    ]
    # Largest fits first, so the pool does not end on one long straggler.
    todo.sort(key=lambda job: (-job[1], job[0].algorithm not in ("lirl", "gpirl")))
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    new_file = not csv_path.exists() or csv_path.stat().st_size == 0
    finished: list[dict] = []
    with csv_path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CSV_FIELDS)
        if new_file:
            writer.writeheader()
        if progress is not None:
            progress(len(todo))
        if not todo:
            return finished
        outcomes = completed(_job, todo, workers, cluster)
        try:
            for record in outcomes:
                writer.writerow(record)
                handle.flush()
                finished.append(record)
                if progress is not None:
                    progress(-1)
        finally:
            outcomes.close()  # a pool or cluster client shut down even on an error or Ctrl-C
    return finished


def summarise(records: list[dict]) -> dict[str, dict[int, dict[str, float]]]:
    """row -> sample size -> mean/std EVD, mean seconds and the number of runs."""
    grouped: dict[str, dict[int, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for record in records:
        grouped[record["row"]][int(record["sample_size"])].append(record)
    summary: dict[str, dict[int, dict[str, float]]] = {}
    for row, by_size in grouped.items():
        summary[row] = {}
        for size, runs in by_size.items():
            evds = np.array([float(r["evd"]) for r in runs])
            summary[row][size] = {
                "evd": float(evds.mean()),
                "evd_std": float(evds.std()),
                "evd_soft": float(np.mean([float(r["evd_soft"]) for r in runs])),
                "seconds": float(np.mean([float(r["seconds"]) for r in runs])),
                "runs": len(runs),
            }
    return summary


def _row_order(keys: Iterable[str]) -> list[Row]:
    rows = parse_rows(keys)
    order = {label: i for i, label in enumerate(PAPER_TABLE)}
    return sorted(rows, key=lambda row: (order.get(row.label, len(order)), row.key))


def write_markdown(records: list[dict], path: Path, command: str = "") -> str:
    """Means in the paper's layout, each cell 'ours (paper)'; plus fit seconds per row."""
    summary = summarise(records)
    sizes = sorted({int(r["sample_size"]) for r in records})
    rows = _row_order(summary)
    expected_runs = len({int(r["seed"]) for r in records})
    lines = [
        "# Table II: mean EVD on the 32x32 objectworld (C = 2, binary features)",
        "",
        "Each cell: our mean EVD over the worlds run (paper's value in parentheses). "
        "Hard-policy EVD on the toolkit's x5 reward scale. A cell marked [n runs] has fewer "
        "worlds than the others (an unfinished sweep; rerunning the command completes it).",
        "",
    ]
    if command:
        lines += [f"Produced by `{command}`.", ""]
    header = "| Algorithm | " + " | ".join(str(s) for s in sizes) + " | runs | mean fit s |"
    lines += [header, "|" + "---|" * (len(sizes) + 3)]
    for row in rows:
        cells = []
        paper = PAPER_TABLE.get(row.label)
        runs = 0
        seconds = []
        for size in sizes:
            stats = summary[row.key].get(size)
            if stats is None:
                cells.append("")
                continue
            runs = max(runs, int(stats["runs"]))
            seconds.append(stats["seconds"])
            reference = ""
            if paper is not None and size in SAMPLE_SIZES:
                reference = f" ({paper[SAMPLE_SIZES.index(size)]:g})"
            partial = f" [{int(stats['runs'])} runs]" if stats["runs"] < expected_runs else ""
            cells.append(f"{stats['evd']:.3g}{reference}{partial}")
        mean_seconds = f"{np.mean(seconds):.2f}" if seconds else ""
        lines.append(f"| {row.label} | " + " | ".join(cells) + f" | {runs} | {mean_seconds} |")
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def plot_figure3(records: list[dict], path: Path) -> None:
    """EVD against sample size (log x): the paper's (a) LIRL 30% and GPIRL, (b) SMMP, SAL, MMP,
    AL, then panels for the other rows, each with the paper's values dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = summarise(records)
    panels = [
        ("(a) LIRL (30%) and GPIRL", ["lirl:0.3", "gpirl"]),
        ("(b) SMMP, SAL, MMP and AL", ["smmp:0.3", "sal:0.3", "mmp", "al"]),
        ("LIRL at 10%, 30%, 50% negatives", ["lirl:0.1", "lirl:0.3", "lirl:0.5"]),
        ("SAL and SMMP at 10% and 50%", ["sal:0.1", "sal:0.5", "smmp:0.1", "smmp:0.5"]),
        ("BIRL, BNP-FIRL and MaxEnt", ["birl", "bnpfirl", "maxent"]),
    ]
    present = [(title, [k for k in keys if k in summary]) for title, keys in panels]
    present = [(title, keys) for title, keys in present if keys]
    others = sorted(set(summary) - {k for _, keys in present for k in keys})
    if others:
        present.append(("other rows", others))
    if not present:
        return
    columns = min(3, len(present))
    lines = (len(present) + columns - 1) // columns
    figure, axes = plt.subplots(lines, columns, figsize=(5.5 * columns, 4.2 * lines), squeeze=False)
    for axis in axes.ravel()[len(present) :]:
        axis.set_visible(False)
    for axis, (title, keys) in zip(axes.ravel(), present):
        for key in keys:
            row = parse_rows([key])[0]
            sizes = sorted(summary[key])
            means = np.array([summary[key][s]["evd"] for s in sizes])
            stds = np.array([summary[key][s]["evd_std"] for s in sizes])
            (line,) = axis.plot(sizes, means, marker="o", label=f"{row.label} (ours)")
            axis.fill_between(
                sizes,
                np.maximum(means - stds, 1e-3),
                means + stds,
                alpha=0.15,
                color=line.get_color(),
            )
            paper = PAPER_TABLE.get(row.label)
            if paper is not None:
                axis.plot(
                    SAMPLE_SIZES,
                    paper,
                    linestyle="--",
                    color=line.get_color(),
                    alpha=0.7,
                    label=f"{row.label} (paper)",
                )
        axis.set_xscale("log")
        axis.set_xlabel("number of demonstrations")
        axis.set_ylabel("expected value difference")
        axis.set_title(title)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7)
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)
