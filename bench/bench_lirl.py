"""LIRL / GPIRL speed and accuracy against Levine's toolkit (times in REFERENCE.md).

Run: .venv/bin/python bench/bench_lirl.py [--quick]

Prints, all measured in this run:
1. full fits (restart scheme included) at 16 and 64 positive demonstrations, 32x32, C=2,
   seed 0, after one warm-up fit, the median (and minimum) of 5: seconds, EVD, the ratio to
   the toolkit's 42.9 s / 329.5 s and to the targets 0.4 s / 3.3 s, and ms per evaluation
   (the same fit repeats the same evaluations; this shared machine moves one fit's time by up
   to 30% between runs); also LIRL with 30% negatives at the same sample sizes;
   then the same fits with 128 random inducing points on top of the visited states
   (random_inducing=128, the setting that meets the paper at 10-40 demonstrations,
   docs/results/random_inducing), median of 3;
2. a warm-started refit after 8 more demonstrations (target 0.2 s);
3. time per objective evaluation against the number of states (n = 16, 32, 64, 128; 64
   demonstrations) and against the number of demonstrations at a fixed inducing set.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations  # noqa: E402
from lirl_ros.core.algorithms.lirl import LIRLObjective, select_inducing_states  # noqa: E402
from lirl_ros.core.engine.evd import evd  # noqa: E402

TOOLKIT_SECONDS = {16: 42.9, 64: 329.5}
TOOLKIT_EVD = {16: 0.12, 64: 0.11}
TARGET_SECONDS = {16: 0.4, 64: 3.3}
WARM_TARGET = 0.2


def counts_of(world: ObjectWorld, positives: int, negatives: int = 0, seed: int = 1):
    demos = sample_demonstrations(world.mdp, world.true_reward, positives, 8, 1.0, rng=seed)
    demos += sample_demonstrations(world.mdp, world.true_reward, negatives, 8, -1.0, rng=seed + 1)
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)


def full_fits(
    world: ObjectWorld, features: np.ndarray, repeats: int, random_inducing: int = 0
) -> None:
    extra = f", random_inducing={random_inducing}" if random_inducing else ""
    print(f"== full fits, 32x32, C=2, seed 0 (toolkit restart scheme{extra}), median of {repeats} ==")
    print(f"{'method':<12}{'demos':>6}{'seconds':>9}{'min s':>7}{'EVD':>8}{'toolkit s':>10}"
          f"{'speed-up':>9}{'target s':>9}{'vs target':>10}{'m':>5}{'evals':>6}{'ms/eval':>8}")
    fit("gpirl", world.mdp, features, counts_of(world, 16))  # warm-up: first-call costs
    for n in (16, 64):
        for name, counts in (
            ("gpirl", counts_of(world, n)),
            ("lirl (30%)", counts_of(world, n - round(0.3 * n), round(0.3 * n))),
        ):
            results = [
                fit(name.split()[0], world.mdp, features, counts, random_inducing=random_inducing)
                for _ in range(repeats)
            ]
            seconds = float(np.median([r.seconds for r in results]))
            result = results[0]
            value = evd(world.mdp, world.true_reward, result.reward)
            print(
                f"{name:<12}{n:>6}{seconds:>9.2f}{min(r.seconds for r in results):>7.2f}"
                f"{value:>8.3f}{TOOLKIT_SECONDS[n]:>10.1f}{TOOLKIT_SECONDS[n] / seconds:>8.0f}x"
                f"{TARGET_SECONDS[n]:>9.1f}{seconds / TARGET_SECONDS[n]:>9.2f}x"
                f"{result.info['inducing_points']:>5}{result.info['evaluations']:>6}"
                f"{1e3 * seconds / result.info['evaluations']:>8.2f}"
            )
    print(f"toolkit EVD at 16 / 64 demonstrations: {TOOLKIT_EVD[16]} / {TOOLKIT_EVD[64]}")


def warm_refit(world: ObjectWorld, features: np.ndarray) -> None:
    print("\n== warm-started refit after 8 more demonstrations ==")
    for n in (16, 64):
        counts = counts_of(world, n)
        first = fit("gpirl", world.mdp, features, counts)
        more = counts.copy()
        for demo in sample_demonstrations(world.mdp, world.true_reward, 8, 8, 1.0, rng=77):
            more.add(demo)
        warm = fit("gpirl", world.mdp, features, more, init=first)
        value = evd(world.mdp, world.true_reward, warm.reward)
        print(
            f"{n}+8 demos: warm refit {warm.seconds:.3f} s (target {WARM_TARGET} s, "
            f"{warm.seconds / WARM_TARGET:.2f}x), EVD {value:.3f}, "
            f"{warm.info['evaluations']} evaluations, cold fit was {first.seconds:.2f} s"
        )


def time_per_evaluation(objective: LIRLObjective, params: np.ndarray, repeats: int = 20) -> float:
    rng = np.random.default_rng(0)
    objective(params)
    started = time.perf_counter()
    for _ in range(repeats):  # nearby points, as an optimiser visits them
        objective(params + rng.normal(scale=1e-2, size=params.shape))
    return (time.perf_counter() - started) / repeats


def per_evaluation(quick: bool) -> None:
    print("\n== time per objective evaluation against S (64 demonstrations) ==")
    print(f"{'n':>5}{'S':>7}{'m':>6}{'F':>5}{'ms/eval':>9}")
    for n in (16, 32, 64) if quick else (16, 32, 64, 128):
        world = ObjectWorld.generate(n, 2, 0)
        features = world.features("binary")
        counts = counts_of(world, 64)
        inducing = select_inducing_states(counts, features, np.random.default_rng(0))
        objective = LIRLObjective(world.mdp, features, counts, inducing)
        params = objective.initial_params(np.random.default_rng(1).uniform(0, 1, len(inducing)))
        ms = 1e3 * time_per_evaluation(objective, params, 5 if n >= 128 else 20)
        print(f"{n:>5}{world.n_states:>7}{len(inducing):>6}{features.shape[1]:>5}{ms:>9.2f}")
    print("\n== time per evaluation against demonstrations, inducing set fixed at 64 (32x32) ==")
    world = ObjectWorld.generate(32, 2, 0)
    features = world.features("binary")
    for n in (16, 64, 256, 1024):
        counts = counts_of(world, n)
        inducing = select_inducing_states(counts, features, np.random.default_rng(0), 64, 64)
        objective = LIRLObjective(world.mdp, features, counts, inducing)
        params = objective.initial_params(np.random.default_rng(1).uniform(0, 1, len(inducing)))
        print(f"{n:>6} demos: {1e3 * time_per_evaluation(objective, params):.2f} ms/eval")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip n = 128, one fit per setting")
    args = parser.parse_args()
    world = ObjectWorld.generate(32, 2, 0)
    features = world.features("binary")
    full_fits(world, features, 1 if args.quick else 5)
    print()
    full_fits(world, features, 1 if args.quick else 3, random_inducing=128)
    warm_refit(world, features)
    per_evaluation(args.quick)


if __name__ == "__main__":
    main()
