"""The paper's baselines on the benchmark world: EVD and fit time against the paper's Table II.

Run: .venv/bin/python bench/bench_baselines.py [--size 32] [--seed 0] [--demos 64]

Every algorithm at its defaults on one objectworld (C = 2, binary features), demonstrations
drawn as bench_lirl.py draws them (positives from rng 1, negatives from rng 2): the positive-only
methods get ``--demos`` positive demonstrations; SAL and SMMP get the same number with 30%
negatives, and AL and MMP are rerun on that mix's positives alone for a paired comparison.
The last column is the paper's Table II mean EVD (8 worlds) at 80 demonstrations.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402

from lirl_ros.core import (  # noqa: E402
    DemonstrationCounts,
    ObjectWorld,
    expected_value_difference,
    fit,
    sample_demonstrations,
)

#: Table II, sample size 80 (SAL and SMMP at 30% negatives).
PAPER_EVD_80 = {
    "maxent": 14.29,
    "al": 31.63,
    "mmp": 32.61,
    "birl": 13.26,
    "bnpfirl": 9.74,
    "sal": 23.70,
    "smmp": 17.51,
}


def counts_of(world: ObjectWorld, positives: int, negatives: int) -> DemonstrationCounts:
    mdp = world.mdp
    demos = sample_demonstrations(mdp, world.true_reward, positives, 8, 1.0, rng=1)
    demos += sample_demonstrations(mdp, world.true_reward, negatives, 8, -1.0, rng=2)
    return DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, mdp.discount)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--demos", type=int, default=64)
    args = parser.parse_args()
    world = ObjectWorld.generate(args.size, 2, seed=args.seed)
    features = world.features("binary")
    negatives = round(0.3 * args.demos)
    positive = counts_of(world, args.demos, 0)
    mixed = counts_of(world, args.demos - negatives, negatives)
    zero = expected_value_difference(world.mdp, world.true_reward, np.zeros(world.n_states))
    print(
        f"== {args.size}x{args.size}, C=2, world seed {args.seed}, binary features "
        f"({features.shape[1]}), zero-reward EVD {zero.hard:.2f} =="
    )
    print(f"{'method':<8}{'demos':>14}{'seconds':>9}{'EVD':>8}{'soft EVD':>10}{'paper@80':>10}")
    runs = [
        (name, positive, f"{args.demos} pos") for name in ("maxent", "al", "mmp", "birl", "bnpfirl")
    ]
    mix = f"{args.demos - negatives}+{negatives} neg"
    runs += [("sal", mixed, mix), ("smmp", mixed, mix)]
    only = mixed.subset(lambda level: level > 0)
    runs += [("al", only, f"{args.demos - negatives} pos"),
             ("mmp", only, f"{args.demos - negatives} pos")]
    for name, counts, label in runs:
        started = time.perf_counter()
        result = fit(name, world.mdp, features, counts)
        seconds = time.perf_counter() - started
        value = expected_value_difference(world.mdp, world.true_reward, result.reward)
        print(
            f"{name:<8}{label:>14}{seconds:>9.2f}{value.hard:>8.2f}{value.soft:>10.2f}"
            f"{PAPER_EVD_80[name]:>10.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
