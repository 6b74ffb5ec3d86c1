"""Does the held-out likelihood pick the better of a warm and a cold refit?

On objectworlds, a fifth of the demonstrations is held out (the learner's Holdout, same draw);
at fixed counts of learned demonstrations LIRL is fitted cold and warm (from the fit picked at
the count before), and each pair is scored by held-out NLL per step, EVD and objective (6).
Prints every pair and how often the lower held-out NLL went with the lower EVD (pairs whose EVD
differs by more than 0.01); docs/lirl.md, "A steadier live estimate".

    .venv/bin/python bench/judge_pairs.py --size 16 --worlds 6
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_steadiness import stream  # noqa: E402

from lirl_ros.core import ObjectWorld  # noqa: E402
from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.engine.evd import evd  # noqa: E402
from lirl_ros.core.online.holdout import Holdout  # noqa: E402
from lirl_ros.core.worlds.validation import held_out_nll  # noqa: E402
from lirl_ros.core.worlds.world import start_distribution  # noqa: E402

#: Learned demonstrations at which both fits are compared (the last: all learned).
COUNTS = (8, 16, 24, 32, 40, 48, 56)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=16)
    parser.add_argument("--worlds", type=int, default=6)
    parser.add_argument("--holdout", type=float, default=0.2)
    args = parser.parse_args()
    agree = total = 0
    for seed in range(args.worlds):
        world = ObjectWorld.generate(args.size, 2, seed)
        hold, learned = Holdout(args.holdout, 0), []
        for demo in stream(world, 80, seed + 1):
            if not hold.takes(world, [(demo.states, demo.actions)], demo.proficiency, None):
                learned.append(demo)
        start, last = start_distribution(world), None
        for n in (*COUNTS, len(learned)):
            counts = DemonstrationCounts.from_demonstrations(
                learned[:n], world.n_states, world.mdp.n_actions, world.mdp.discount)
            fits = {"cold": fit("lirl", world.mdp, world.feature_matrix, counts, seed=0)}
            if last is not None:
                fits["warm"] = fit("lirl", world.mdp, world.feature_matrix, counts, seed=0,
                                   init=last)
            scores = {name: (held_out_nll(world, f.reward, list(hold.kept)),
                             evd(world.mdp, world.true_reward, f.reward, start=start),
                             f.objective) for name, f in fits.items()}
            if "warm" in scores:
                (nw, ew, ow), (nc, ec, oc) = scores["warm"], scores["cold"]
                if abs(ew - ec) > 0.01:
                    total += 1
                    agree += (nw < nc) == (ew < ec)
                print(f"world {seed} n {n:3d}  held-out NLL warm {nw:.4f} cold {nc:.4f}  "
                      f"EVD warm {ew:.4f} cold {ec:.4f}  objective warm {ow:.1f} cold {oc:.1f}",
                      flush=True)
            last = fits[min(scores, key=lambda name: scores[name][0])]  # the likelier one
    print(f"size {args.size}: the lower held-out NLL went with the lower EVD in {agree} of "
          f"{total} pairs (EVD differing by > 0.01)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
