"""How often a refit of the online learner is much worse than the best one before it.

Streams demonstrations as the default session does (three experts, then one inverted-reward
demonstrator, repeating), refitting every N through OnlineLearner, the core path of the live
learner and of offline replay, on many worlds: with warm starts (the learner's default: a
refit continues the last fit, cold with restarts whenever the data doubled) and with every refit
cold. A refit is "much worse" when its EVD is more than twice the best EVD before it and worse
by more than --floor. Prints both in one run (docs/lirl.md, "A steadier live estimate").

    .venv/bin/python bench/bench_steadiness.py --sizes 16,32 --worlds 8
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lirl_ros.core import ObjectWorld, sample_demonstrations  # noqa: E402
from lirl_ros.core.online.config import learner_config  # noqa: E402
from lirl_ros.core.online.learner import OnlineLearner  # noqa: E402


def stream(world: ObjectWorld, n: int, seed: int) -> list:
    positives = sample_demonstrations(world.mdp, world.true_reward, n, 8, 1.0, rng=seed)
    negatives = sample_demonstrations(world.mdp, world.true_reward, n // 3 + 1, 8, -1.0,
                                      rng=seed + 1000)
    out = []
    for i in range(n):
        out.append(positives[i])
        if i % 3 == 2:
            out.append(negatives[i // 3])
    return out[:n]


#: The warm-start rules compared: name -> LearnerConfig settings.
RULES = {
    "default": {},
    "cold_at_doubling": {"cold_refits_until": 0},
    "cold_until_8": {"cold_refits_until": 8},
    "always_cold": {"warm_start": False},
    # A fifth of the demonstrations held out: the learner's rule on the rest (what a user
    # gives up to judge), and the held-out likelihood choosing between a warm and a cold fit.
    "holdout_only": {"holdout": 0.2},
    "held_out_judge": {"holdout": 0.2, "select": "held_out"},
}


def session(world: ObjectWorld, demos: list, every: int, rule: dict, early: bool) -> list[tuple]:
    learner = OnlineLearner(learner_config(algorithm="lirl", refit_every_n=every,
                                           early_refits=early, **rule))
    learner.set_world(world)
    rows = []
    for demo in demos:
        learner.add(demo.states, demo.actions, demo.proficiency, world.world_id)
        if learner.refit_wanted():
            report = learner.refit().report
            rows.append((report.n_demonstrations, report.evd, report.seconds))
    return rows


def much_worse(evds: list[float], floor: float) -> int:
    count, best = 0, np.inf
    for value in evds:
        if value > 2.0 * best and value - best > floor:
            count += 1
        best = min(best, value)
    return count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="16,32")
    parser.add_argument("--worlds", type=int, default=8)
    parser.add_argument("--demos", type=int, default=80)
    parser.add_argument("--every", type=int, default=8)
    parser.add_argument("--floor", type=float, default=0.05)
    parser.add_argument("--rules", default=",".join(RULES), help="which of " + ", ".join(RULES))
    parser.add_argument("--no-early", action="store_true", help="refit every N only")
    args = parser.parse_args()
    print(f"# {args.worlds} worlds per size, {args.demos} demonstrations (a quarter inverted), "
          f"LIRL refit every {args.every}; 'much worse' = EVD > 2x the best before and "
          f"> best + {args.floor}")
    print(f"# early refits: {not args.no_early}")
    print("size  rule              refits  much_worse  mean_evd  final_evd_mean  "
          "final_evd_median  fit_s_total")
    for size in (int(s) for s in args.sizes.split(",")):
        for name in args.rules.split(","):
            refits = worse = 0
            finals, every_evd, seconds = [], [], 0.0
            started = time.perf_counter()
            for seed in range(args.worlds):
                world = ObjectWorld.generate(size, 2, seed)
                rows = session(world, stream(world, args.demos, seed + 1), args.every,
                               RULES[name], not args.no_early)
                evds = [e for _, e, _ in rows]
                every_evd += evds
                refits += len(evds)
                worse += much_worse(evds, args.floor)
                finals.append(evds[-1])
                seconds += sum(s for _, _, s in rows)
                print(f"#   {size} {name} world {seed}: " +
                      " ".join(f"{e:.3g}" for e in evds), file=sys.stderr, flush=True)
            print(f"{size:4d}  {name:16s}  {refits:6d}  {worse:10d}  {np.mean(every_evd):8.4g}  "
                  f"{np.mean(finals):14.4g}  {np.median(finals):16.4g}  {seconds:11.1f}"
                  f"   ({time.perf_counter() - started:.0f} s wall)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
