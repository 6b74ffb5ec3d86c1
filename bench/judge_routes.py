"""Held-out likelihood as a judge among candidate fits, on the route bench's maps.

Run: .venv/bin/python bench/judge_routes.py [--maps 3] [--drives 40] [--holdout 0.2]

Issue 23's item 3 asks whether held-out drives should choose among candidate fits instead of
the training objective. Per generated map (core.worlds.zones, as bench/bench_routes.py), a
share of the good and of the bad drives is held out; each candidate (LIRL with a learned
level and with reward_level=zero, GPIRL, MaxEnt; goal-conditioned) fits the rest; the judge
picks the candidate whose reward gives the held-out drives the lowest negative log-likelihood
per step (core.worlds.validation.held_out_nll, the goal-conditioned model every candidate
fitted). Printed: each candidate's regret ratio on new pairs (as bench_routes judges it), the
judge's pick's, the best candidate's on each map (an oracle no user has), and how often the
pick was the best. No true reward is used to pick.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
from bench_routes import each_map, map_arguments  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts  # noqa: E402
from lirl_ros.core.engine.goals import DemonstratorOptions  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes  # noqa: E402
from lirl_ros.core.robotlog.simulate import route_demonstrations as demonstrations  # noqa: E402
from lirl_ros.core.worlds.validation import (  # noqa: E402  # noqa: E402
    HeldOutDrive,
    held_out_nll,
    random_pairs,
    route_regret,
    routes_on,
)
from lirl_ros.core.worlds.zones import zoned_map  # noqa: E402

#: name -> (algorithm, options)
CANDIDATES = {
    "lirl": ("lirl", {}),
    "lirl level 0": ("lirl", {"reward_level": "zero"}),
    "gpirl": ("gpirl", {}),
    "maxent": ("maxent", {}),
}
GOAL = DemonstratorOptions(demonstrator_model="goal")


def held_out(world, demos) -> list[HeldOutDrive]:
    """Demonstrations as held-out pieces (their cells end where the last move goes)."""
    intended = world.mdp.successors
    return [HeldOutDrive(d, np.append(d.states, intended[d.states[-1], d.actions[-1],
                                                         d.actions[-1]])) for d in demos]


def split(demos, share: float, rng: np.random.Generator):
    """(kept, held out): each demonstration held out with probability `share`."""
    out = rng.random(len(demos)) < share
    return [d for d, o in zip(demos, out) if not o], [d for d, o in zip(demos, out) if o]


def run_map(args: argparse.Namespace, kind: str, seed: int) -> dict[str, tuple[float, float]]:
    world = zoned_map(args.width, args.height, seed, kind, resolution=0.25)
    hidden = routes_on(world, world.true_reward)
    rng = np.random.default_rng([seed, 7])
    pairs = random_pairs(world, args.pairs, rng, hidden)
    demos = (demonstrations(world, drive_routes(world, 1.0, args.drives, rng), 1.0)
             + demonstrations(world, drive_routes(world, -1.0, max(1, args.drives // 3), rng),
                              -1.0))
    kept, held = split(demos, args.holdout, np.random.default_rng([seed, 11]))
    mdp = world.mdp
    counts = DemonstrationCounts.from_demonstrations(kept, mdp.n_states, mdp.n_actions,
                                                     mdp.discount)
    pieces = held_out(world, held)
    row = {}
    for name, (algorithm, options) in CANDIDATES.items():
        result = fit(algorithm, mdp, world.feature_matrix, counts, seed=seed,
                     demonstrator_model="goal", **options)
        row[name] = (held_out_nll(world, result.reward, pieces, GOAL),
                     route_regret(world, result.reward, hidden, pairs, result.free_reward)[0])
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    map_arguments(parser, maps=3)
    parser.add_argument("--drives", type=int, default=40, help="good drives (a third as many bad)")
    parser.add_argument("--holdout", type=float, default=0.2)
    args = parser.parse_args()
    rows = []
    for kind, seed in each_map(args):
        row = run_map(args, kind, seed)
        rows.append(row)
        pick = min(row, key=lambda n: row[n][0])
        print(f"{kind} map {seed}: " + ", ".join(
            f"{n} nll {v[0]:.4f} regret {v[1]:.3f}" for n, v in row.items())
            + f" | judge picks {pick}", flush=True)
    names = list(CANDIDATES)
    regret = np.array([[r[n][1] for n in names] for r in rows])
    nll = np.array([[r[n][0] for n in names] for r in rows])
    picked = regret[np.arange(len(rows)), np.argmin(nll, axis=1)]
    best = regret.min(axis=1)
    print(f"\n== held-out judge on {len(rows)} maps, {args.drives} good drives, "
          f"{args.holdout:.0%} held out (regret ratio, mean and median over maps) ==")
    for k, name in enumerate(names):
        print(f"{name:<14}{regret[:, k].mean():.3f}  {np.median(regret[:, k]):.3f}")
    print(f"{'judge':<14}{picked.mean():.3f}  {np.median(picked):.3f}")
    print(f"{'best (oracle)':<14}{best.mean():.3f}  {np.median(best):.3f}")
    print(f"the judge picked the best candidate on {int(np.sum(picked == best))} of {len(rows)}")


if __name__ == "__main__":
    main()
