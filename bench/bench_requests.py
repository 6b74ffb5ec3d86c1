"""The request policy's cost per refit: a cold plan against the warm RequestPlanner, paired.

Runs the active loop of `lirl bench active` (OnlineLearner refits every 4 demonstrations up to
80, all at proficiency 1, each next block starting at the visit requests) and after every refit
times the same plan twice, cold (core.requests.plan_requests: a soft solve from zero) and warm
(the RequestPlanner the learner node and the bench keep per world), in alternating order,
beside that refit's own time. Prints per world and overall the request/refit shares (median, max) of both and whether
the two chose the same cells (docs/lirl.md, "Active demonstration requests").

    .venv/bin/python bench/bench_requests.py --world objectworld --seeds 0,1,2
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lirl_ros.core import sample_demonstrations  # noqa: E402
from lirl_ros.core.online.config import learner_config  # noqa: E402
from lirl_ros.core.online.learner import OnlineLearner  # noqa: E402
from lirl_ros.core.online.requests import RequestPlanner, plan_requests  # noqa: E402
from lirl_ros.core.worlds.world import start_distribution  # noqa: E402
from lirl_ros.runs.active import ActiveConfig, make_world  # noqa: E402


def one_world(config: ActiveConfig, seed: int) -> list[tuple[float, float, float, bool]]:
    """(refit s, cold request s, warm request s, same cells) after every refit of one world."""
    world = make_world(config, seed)
    learner = OnlineLearner(learner_config(algorithm="lirl", seed=seed))
    learner.set_world(world)
    planner = RequestPlanner(world)
    rng = np.random.default_rng(seed)
    start = start_distribution(world)
    out = []
    for block in range(config.max_demos // config.refit_every):
        for demo in sample_demonstrations(world.mdp, world.true_reward, config.refit_every,
                                          config.length, 1.0, rng, start=start):
            learner.add(demo.states, demo.actions, 1.0)
        report = learner.refit().report
        state = learner.state()
        args = (state.reward, state.variance, config.refit_every, "visit")
        seconds = {}
        for kind in (("cold", "warm") if block % 2 == 0 else ("warm", "cold")):
            began = time.perf_counter()
            if kind == "cold":
                cold = plan_requests(world, *args, spread=config.spread, seed=block)
            else:
                warm = planner.plan(*args, spread=config.spread, seed=block)
            seconds[kind] = time.perf_counter() - began
        out.append((report.seconds, seconds["cold"], seconds["warm"],
                    cold.cells.tolist() == warm.cells.tolist()))
        start = np.zeros(world.n_states)
        start[warm.cells] = 1.0 / len(warm.cells)
    return out


def shares(rows: list[tuple[float, float, float, bool]]) -> str:
    refit = np.array([r[0] for r in rows])
    text = []
    for name, column in (("cold", 1), ("warm", 2)):
        request = np.array([r[column] for r in rows])
        share = 100 * request / refit
        text.append(f"{name} {1000 * np.median(request):.2f} ms median "
                    f"({np.median(share):.2f}% of its refit, max {share.max():.2f}%)")
    same = sum(r[3] for r in rows)
    return "; ".join(text) + f"; same cells {same}/{len(rows)}; refit min {refit.min():.2f} s"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", choices=("objectworld", "map"), default="objectworld")
    parser.add_argument("--seeds", default="0,1,2")
    args = parser.parse_args()
    config = ActiveConfig(world=args.world, length=40 if args.world == "map" else 8)
    everything = []
    for seed in (int(s) for s in args.seeds.split(",")):
        rows = one_world(config, seed)
        everything += rows
        print(f"{args.world} seed {seed}: {shares(rows)}", flush=True)
    print(f"{args.world} all {len(everything)} refits: {shares(everything)}")


if __name__ == "__main__":
    main()
