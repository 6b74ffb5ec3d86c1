"""Where the active bench's demonstrations went, against where the EVD looks.

The EVD weighs every start alike and scores the learned reward's optimal policy, so what a
fit needs most is demonstrations where the true optimal policy goes from uniform starts. For
each (world, policy) of `lirl bench active` (the same runs, via run_loop's on_demonstration)
this prints, after the first N demonstrations, averaged over worlds:

- occupancy covered: the share of the true optimal policy's discounted occupancy (uniform
  start) on cells some demonstration visited;
- start weight: the optimal occupancy at the demonstrations' start cells, in units of its
  mean over the free cells (1 for uniform starts on average, above 1 for starts where the
  optimal policy goes more than on average);
- distinct cells the demonstrations visited, and their states' mean true reward.

    .venv/bin/python bench/active_coverage.py --world objectworld --seeds 0,1,2,3 --max-demos 40
"""

from __future__ import annotations

import argparse
import os
from collections import defaultdict

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lirl_ros.core.worlds.world import start_distribution  # noqa: E402
from lirl_ros.runs.active import BENCH_POLICIES, ActiveConfig, make_world, run_loop  # noqa: E402

CHECKPOINTS = (8, 12, 16, 20, 28, 40, 60, 80)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", choices=("objectworld", "map"), default="objectworld")
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--max-demos", type=int, default=40)
    parser.add_argument("--policies", default=",".join(BENCH_POLICIES))
    args = parser.parse_args()
    config = ActiveConfig(world=args.world, length=40 if args.world == "map" else 8,
                          max_demos=args.max_demos)
    found: dict[tuple[str, int], list[tuple[float, float, float, float]]] = defaultdict(list)
    for seed in (int(s) for s in args.seeds.split(",")):
        world = make_world(config, seed)
        truth = np.asarray(world.true_reward, dtype=np.float64)
        optimal = world.mdp.solve_hard(truth).policy
        uniform = start_distribution(world)
        occupancy = world.mdp.occupancy(optimal, uniform)
        occupancy = occupancy / occupancy.sum()
        mean_free = float(occupancy[uniform > 0].mean())
        for policy in args.policies.split(","):
            paths: list[np.ndarray] = []
            run_loop(world, policy, config, seed,
                     on_demonstration=lambda demo, into=paths: into.append(demo.states))
            for n in (c for c in CHECKPOINTS if c <= len(paths)):
                visited = np.unique(np.concatenate(paths[:n]))
                starts = np.array([path[0] for path in paths[:n]])
                states = np.concatenate(paths[:n])
                found[(policy, n)].append((
                    float(occupancy[visited].sum()),
                    float(occupancy[starts].mean() / mean_free),
                    float(len(visited)),
                    float(truth[states].mean()),
                ))
    print(f"{args.world}, worlds {args.seeds}: mean over worlds after N demonstrations")
    print("policy        N    occupancy covered  start weight  distinct cells  mean true reward")
    for (policy, n), values in sorted(found.items(), key=lambda item: (item[0][1], item[0][0])):
        covered, weight, cells, reward = np.mean(values, axis=0)
        print(f"{policy:13s} {n:3d}  {covered:17.3f}  {weight:12.2f}  {cells:14.0f}  "
              f"{reward:+16.3f}")


if __name__ == "__main__":
    main()
