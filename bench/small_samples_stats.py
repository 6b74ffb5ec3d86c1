"""Table II's small-sample cells with 95% bootstrap intervals (the small-samples round).

Reads `lirl bench table2` CSVs (rows lirl:0.3 and gpirl, one CSV per inducing option) and
writes, per option and sample size: each row's mean EVD over the worlds with a 95% percentile
bootstrap interval (worlds resampled with replacement), the paired per-world difference
LIRL (30%) - GPIRL with its interval (the same resampled worlds for both rows), how many worlds
LIRL wins, the paper's values beside them, and two verdicts: does
"LIRL better than GPIRL at the same number of demonstrations" hold (the difference's interval
entirely below 0), and do the paper's numbers fall inside our intervals. Plus a plot.

Usage: python bench/small_samples_stats.py [--out docs/results/small_samples_32]
    [--config "toolkit inducing set=default" --config "random_inducing=128=random_inducing128"]
    [--resamples 10000]
Each config is LABEL=FOLDER under OUT holding table2.csv; OUT/stats.md and OUT/small_samples.png
are written.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from lirl_ros.runs.table2 import PAPER_TABLE, SAMPLE_SIZES, read_results

LIRL, GPIRL = "lirl:0.3", "gpirl"
LABELS = {LIRL: "LIRL (30%)", GPIRL: "GPIRL"}
DEFAULT_CONFIGS = ("toolkit inducing set (default)=default",
                   "random_inducing=128=random_inducing128")
#: Seed of the bootstrap's resampling (the intervals are reproducible).
BOOTSTRAP_SEED = 20260614
LEVEL = 0.95
#: Worlds behind each of the paper's Table II means.
PAPER_WORLDS = 8


def per_world(records: list[dict]) -> dict[tuple[str, int], dict[int, float]]:
    """(row, size) -> world seed -> hard EVD."""
    table: dict[tuple[str, int], dict[int, float]] = {}
    for record in records:
        table.setdefault((record["row"], int(record["sample_size"])), {})[int(record["seed"])] = (
            float(record["evd"])
        )
    return table


def bootstrap_means(values: np.ndarray, resamples: int, rng: np.random.Generator) -> np.ndarray:
    """Means of `resamples` resamples of the rows of values (worlds), with replacement.

    values may be (worlds,) or (worlds, k): the columns share each resample (a paired design).
    """
    picks = rng.integers(0, len(values), size=(resamples, len(values)))
    return values[picks].mean(axis=1)


def interval(draws: np.ndarray) -> tuple[float, float]:
    """The 95% percentile interval of bootstrap draws."""
    tail = 100 * (1 - LEVEL) / 2
    low, high = np.percentile(draws, [tail, 100 - tail])
    return float(low), float(high)


def cell_stats(lirl: dict[int, float], gpirl: dict[int, float], resamples: int, seed: int) -> dict:
    """Means, intervals and the paired difference on the worlds both rows have."""
    worlds = sorted(set(lirl) & set(gpirl))
    values = np.array([[lirl[w], gpirl[w]] for w in worlds])
    rng = np.random.default_rng(seed)
    draws = bootstrap_means(values, resamples, rng)  # (resamples, 2): same worlds for both
    # What an 8-world mean like the paper's spreads over: 8 of these worlds, with replacement.
    picks = rng.integers(0, len(worlds), size=(resamples, PAPER_WORLDS))
    eight = values[picks].mean(axis=1)
    difference = values[:, 0] - values[:, 1]
    difference_draws = draws[:, 0] - draws[:, 1]
    return {
        "worlds": len(worlds),
        "lirl": float(values[:, 0].mean()), "lirl_ci": interval(draws[:, 0]),
        "gpirl": float(values[:, 1].mean()), "gpirl_ci": interval(draws[:, 1]),
        "lirl_median": float(np.median(values[:, 0])),
        "gpirl_median": float(np.median(values[:, 1])),
        "lirl_8": interval(eight[:, 0]),
        "gpirl_8": interval(eight[:, 1]),
        "difference_8": interval(eight[:, 0] - eight[:, 1]),
        "difference": float(difference.mean()), "difference_ci": interval(difference_draws),
        "difference_median": float(np.median(difference)),
        "lirl_wins": int(np.sum(difference < 0)),
        "sign_p": sign_test(int(np.sum(difference < 0)), int(np.sum(difference > 0))),
        "per_world": {w: (float(a), float(b)) for w, (a, b) in zip(worlds, values)},
    }


def sign_test(wins: int, losses: int) -> float:
    """Two-sided exact sign test p-value (ties dropped): how surprising the win count is if
    neither method is better in a world more often than the other."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(wins, losses) + 1)) / 2**n
    return min(1.0, 2 * tail)


def verdict(low: float, high: float) -> str:
    """What the paired difference's interval says about 'LIRL better than GPIRL'."""
    if high < 0:
        return "holds (LIRL lower)"
    if low > 0:
        return "reversed (GPIRL lower)"
    return "not shown (interval spans 0)"


def inside(value: float, bounds: tuple[float, float]) -> str:
    return "inside" if bounds[0] <= value <= bounds[1] else (
        "below" if value < bounds[0] else "above")


def paper(row: str, size: int) -> float:
    return PAPER_TABLE[LABELS[row]][SAMPLE_SIZES.index(size)]


def analyse(out: Path, configs: list[tuple[str, str]], resamples: int) -> dict:
    """config label -> size -> cell_stats, for every size both rows have."""
    results: dict[str, dict[int, dict]] = {}
    for label, folder in configs:
        table = per_world(read_results(out / folder / "table2.csv"))
        sizes = sorted({s for r, s in table if r == LIRL} & {s for r, s in table if r == GPIRL})
        results[label] = {
            size: cell_stats(
                table[(LIRL, size)], table[(GPIRL, size)], resamples, BOOTSTRAP_SEED + size
            )
            for size in sizes
        }
    return results


def fmt_range(bounds: tuple[float, float]) -> str:
    return f"[{bounds[0]:.2f}, {bounds[1]:.2f}]"


def fmt_ci(mean: float, bounds: tuple[float, float]) -> str:
    return f"{mean:.3f} [{bounds[0]:.3f}, {bounds[1]:.3f}]"


def markdown(results: dict, resamples: int) -> str:
    lines = [
        "Mean hard EVD over worlds [95% percentile bootstrap interval, "
        f"{resamples} resamples of the worlds]; median in the next columns; paper = Table II of "
        "the paper (8 worlds, toolkit inducing set). Difference = LIRL (30%) - GPIRL per world "
        "(negative: LIRL better), resampled pairwise.",
        "",
        "| inducing set | N | worlds | LIRL (30%) | paper | GPIRL | paper | median LIRL / GPIRL "
        "| LIRL - GPIRL | median diff | LIRL wins | sign-test p |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, by_size in results.items():
        for size, c in by_size.items():
            lines.append(
                f"| {label} | {size} | {c['worlds']} | {fmt_ci(c['lirl'], c['lirl_ci'])} | "
                f"{paper(LIRL, size):g} | {fmt_ci(c['gpirl'], c['gpirl_ci'])} | "
                f"{paper(GPIRL, size):g} | {c['lirl_median']:.3f} / {c['gpirl_median']:.3f} | "
                f"{fmt_ci(c['difference'], c['difference_ci'])} | {c['difference_median']:+.3f} "
                f"| {c['lirl_wins']} of {c['worlds']} | {c['sign_p']:.3g} |"
            )
    lines += [
        "",
        "Verdicts. 'in our interval': the paper's value against our 95% interval of the mean; "
        "'8-world range': against the 95% range of means of 8 worlds drawn from ours (what an "
        "8-world mean like the paper's spreads over).",
        "",
        "| inducing set | N | LIRL better than GPIRL? | paper LIRL: interval / 8-world range "
        "| paper GPIRL: interval / 8-world range | paper difference | interval / 8-world range |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, by_size in results.items():
        for size, c in by_size.items():
            paper_difference = paper(LIRL, size) - paper(GPIRL, size)
            cells = [
                f"{inside(value, c[key])} / {inside(value, c[key8])} {fmt_range(c[key8])}"
                for value, key, key8 in (
                    (paper(LIRL, size), "lirl_ci", "lirl_8"),
                    (paper(GPIRL, size), "gpirl_ci", "gpirl_8"),
                    (paper_difference, "difference_ci", "difference_8"),
                )
            ]
            lines.append(
                f"| {label} | {size} | {verdict(*c['difference_ci'])} | {cells[0]} | {cells[1]} "
                f"| {paper_difference:+.2f} | {cells[2]} |"
            )
    return "\n".join(lines) + "\n"


def plot(results: dict, path: Path) -> None:
    """Per inducing set: mean EVD with intervals against N, the paper dashed, worlds as dots;
    last panel: the paired difference with its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = len(results) + 1
    figure, axes = plt.subplots(1, panels, figsize=(5.2 * panels, 4.2))
    colours = {LIRL: "tab:blue", GPIRL: "tab:orange"}
    for axis, (label, by_size) in zip(axes, results.items()):
        sizes = sorted(by_size)
        for k, row in enumerate((LIRL, GPIRL)):
            key = "lirl" if row == LIRL else "gpirl"
            shift = 0.96 if k == 0 else 1.04  # side by side on the log axis
            xs = [s * shift for s in sizes]
            means = np.array([by_size[s][key] for s in sizes])
            bounds = np.array([by_size[s][f"{key}_ci"] for s in sizes])
            axis.errorbar(
                xs,
                means,
                yerr=[means - bounds[:, 0], bounds[:, 1] - means],
                marker="o",
                capsize=4,
                color=colours[row],
                label=f"{LABELS[row]} (ours)",
            )
            for x, s in zip(xs, sizes):
                worlds = [pair[k] for pair in by_size[s]["per_world"].values()]
                axis.scatter([x] * len(worlds), worlds, s=6, alpha=0.25, color=colours[row])
            axis.plot(sizes, [paper(row, s) for s in sizes], linestyle="--", color=colours[row],
                      label=f"{LABELS[row]} (paper)")
        axis.set(xscale="log", yscale="log", xlabel="demonstrations", ylabel="hard EVD",
                 title=label)
        axis.set_xticks(sizes, [str(s) for s in sizes])
        axis.minorticks_off()
        axis.legend(fontsize=7)
    axis = axes[-1]
    for k, (label, by_size) in enumerate(results.items()):
        sizes = sorted(by_size)
        xs = [s * (0.96 + 0.08 * k) for s in sizes]
        means = np.array([by_size[s]["difference"] for s in sizes])
        bounds = np.array([by_size[s]["difference_ci"] for s in sizes])
        axis.errorbar(xs, means, yerr=[means - bounds[:, 0], bounds[:, 1] - means], marker="o",
                      capsize=4, label=label)
    sizes = sorted(next(iter(results.values())))
    axis.plot(sizes, [paper(LIRL, s) - paper(GPIRL, s) for s in sizes], "k--", label="paper")
    axis.axhline(0.0, color="grey", linewidth=0.8)
    axis.set(xscale="log", xlabel="demonstrations", ylabel="mean EVD, LIRL (30%) - GPIRL",
             title="paired difference (negative: LIRL better)")
    axis.set_xticks(sizes, [str(s) for s in sizes])
    axis.minorticks_off()
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("docs/results/small_samples_32"))
    parser.add_argument("--config", action="append", default=None, metavar="LABEL=FOLDER")
    parser.add_argument("--resamples", type=int, default=10_000)
    args = parser.parse_args(argv)
    configs = [tuple(spec.rsplit("=", 1)) for spec in (args.config or DEFAULT_CONFIGS)]
    results = analyse(args.out, configs, args.resamples)
    text = markdown(results, args.resamples)
    (args.out / "stats.md").write_text(text)
    plot(results, args.out / "small_samples.png")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
