"""Which reward does the goal-conditioned likelihood prefer: the fitted one or the truth's shape?

A diagnostic of the route bench's gap (issue 23): if the fitted reward explains the drives
better than every reward of the hidden cost's own shape, a better optimiser cannot close the
gap; the model is what differs from the drivers. Per generated map (bench_routes' maps, drivers
and pairs), LIRL and MaxEnt are fitted goal-conditioned; the truth's shape is the reward whose
model step cost is a times the drivers' planner cost (softplus(-r) + log d = a c_hidden, for a
on a grid), the shape the model would learn if its drivers were its own. Printed per map and
over maps: each group's NLL per step at the fit and at the best a (NaN where every a leaves the
path sums' float range), the fit's regret ratio, and
the fit's mean step cost by kind of cell (open ground beside a wall, other open ground, slow,
keepout) over its open ground's.

    .venv/bin/python bench/route_likelihood.py --maps 3 --kinds terrain rooms --moves 4
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np  # noqa: E402
from bench_routes import each_map, interval, map_arguments  # noqa: E402
from scipy import ndimage  # noqa: E402

from lirl_ros.core.algorithms.registry import fit  # noqa: E402
from lirl_ros.core.engine.demos import DemonstrationCounts, proficiency_reward_scale  # noqa: E402
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for  # noqa: E402
from lirl_ros.core.robotlog.simulate import drive_routes  # noqa: E402
from lirl_ros.core.robotlog.simulate import route_demonstrations as demonstrations  # noqa: E402
from lirl_ros.core.worlds.validation import random_pairs, route_regret, routes_on  # noqa: E402
from lirl_ros.core.worlds.zones import KEEPOUT_LAYER, SPEED_LAYER, zoned_map  # noqa: E402

#: Scales a of the truth's shape tried (model step cost = a x planner cost).
SCALES = (1.5, 2.0, 3.0, 4.0, 5.0)


def group_nll(goals, counts: DemonstrationCounts, reward: np.ndarray) -> np.ndarray:
    """Each proficiency group's NLL per step under a reward (NaN where out of float range)."""
    out = []
    for i, level in enumerate(counts.proficiencies):
        steps = counts.state_action[i].sum()
        try:
            value = goals(i, proficiency_reward_scale(level) * reward)[0]
        except FloatingPointError:
            value = np.nan
        out.append(-value / steps)
    return np.asarray(out)


def run_map(args: argparse.Namespace, kind: str, seed: int) -> dict[str, float]:
    world = zoned_map(args.width, args.height, seed, kind, resolution=0.25, moves=args.moves)
    hidden = routes_on(world, world.true_reward)
    rng = np.random.default_rng([seed, 7])
    pairs = random_pairs(world, args.pairs, rng, hidden)
    good = drive_routes(world, 1.0, args.drives, rng)
    bad = drive_routes(world, -1.0, max(1, args.drives // 3), rng)
    demos = demonstrations(world, good, 1.0) + demonstrations(world, bad, -1.0)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                     world.mdp.discount)
    goals = goal_likelihood_for(world.mdp, counts, DemonstratorOptions())
    g = world.geometry
    planner = hidden.cost  # the drivers' cell cost (inf where blocked)
    free = ~world.blocked
    log_degree = -goals.log_scale
    row: dict[str, float] = {}
    best = None
    for a in SCALES:
        step = np.where(free, a * np.where(free, planner, 1.0) - log_degree, 1.0)
        if np.any(step[free] <= 0):
            continue
        truth = -np.log(np.expm1(step))  # softplus(-r) = step
        nll = group_nll(goals, counts, truth)
        if np.isfinite(nll[0]) and (best is None or nll[0] < best[0][0]):
            best = (nll, a)
    # NaN where every a leaves float range (a route through many dear cells: docs/results/routes)
    nll, a = best if best is not None else ((np.nan, np.nan), np.nan)
    row["truth's shape: good NLL/step"], row["truth's shape: bad NLL/step"] = nll
    row["truth's shape: a"] = a
    keepout = world.layers[KEEPOUT_LAYER] > 0
    slow = world.layers[SPEED_LAYER] > 0
    walls = world.blocked.reshape(g.height, g.width)
    beside = ndimage.binary_dilation(walls, np.ones((3, 3), bool)).ravel() & free
    open_ground = free & ~keepout & ~slow
    kinds = {"beside a wall": open_ground & beside, "slow": slow & free,
             "keepout": keepout & free}
    for algorithm in args.algorithms:
        result = fit(algorithm, world.mdp, world.feature_matrix, counts, seed=seed,
                     demonstrator_model="goal")
        nll = group_nll(goals, counts, result.reward)
        row[f"{algorithm}: good NLL/step"], row[f"{algorithm}: bad NLL/step"] = nll
        row[f"{algorithm}: regret"] = route_regret(world, result.reward, hidden, pairs)[0]
        cost = goals.step_cost(result.reward) + log_degree
        other = cost[open_ground & ~beside].mean()
        for name, mask in kinds.items():
            row[f"{algorithm}: step cost {name} / open"] = (
                float(cost[mask].mean() / other) if mask.any() else np.nan)
    return row


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    map_arguments(parser, maps=3)
    parser.add_argument("--drives", type=int, default=40, help="good drives (a third as many bad)")
    parser.add_argument("--moves", type=int, default=4, choices=(4, 8))
    parser.add_argument("--algorithms", nargs="+", default=["lirl", "maxent"])
    args = parser.parse_args()
    rows = []
    for kind, seed in each_map(args):
        row = run_map(args, kind, seed)
        rows.append(row)
        print(f"{kind} map {seed}: " + ", ".join(f"{k} {v:.3f}" for k, v in row.items()),
              flush=True)
    print(f"\n== the likelihood's preference: {len(rows)} maps, {args.drives} good drives, "
          f"{args.moves} moves (mean +- 95% interval) ==")
    for key in rows[0]:
        values = [r[key] for r in rows if np.isfinite(r[key])]
        print(f"{key:<44}{interval(values) if values else 'nan'}"
              + ("" if len(values) == len(rows) else f" ({len(values)} maps)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
