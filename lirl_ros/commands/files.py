"""`lirl world`, `lirl demos`, `lirl fit`, `lirl evd`: the core on files, for any tabular MDP."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.commands import CommandError, fit_options
from lirl_ros.core import (
    ALGORITHMS,
    DemonstrationCounts,
    ObjectWorld,
    expected_value_difference,
    fit,
    sample_demonstrations,
)
from lirl_ros.core import io as lio


def register(subparsers: argparse._SubParsersAction) -> None:
    world = subparsers.add_parser("world", help="write a WORLD.npz (objectworld)")
    world_kinds = world.add_subparsers(dest="kind", required=True, metavar="KIND")
    objectworld = world_kinds.add_parser("objectworld", help="Levine's objectworld")
    objectworld.add_argument("--size", type=int, default=32)
    objectworld.add_argument("--colors", type=int, default=2)
    objectworld.add_argument("--seed", type=int, default=0)
    objectworld.add_argument("--determinism", type=float, default=0.7)
    objectworld.add_argument("--discount", type=float, default=0.9)
    objectworld.add_argument("--features", choices=["binary", "continuous"], default="binary")
    objectworld.add_argument("--out", type=Path, required=True)
    objectworld.set_defaults(handler=cmd_world)

    demos = subparsers.add_parser("demos", help="sample a DEMOS.npz from a WORLD.npz")
    demos.add_argument("--world", type=Path, required=True)
    demos.add_argument("--count", type=int, default=64)
    demos.add_argument("--length", type=int, default=8)
    demos.add_argument(
        "--negative-fraction",
        type=float,
        default=0.0,
        help="fraction of demonstrations from the inverted-reward demonstrator (proficiency -1)",
    )
    demos.add_argument(
        "--proficiency", type=float, default=1.0, help="proficiency of the other demonstrations"
    )
    demos.add_argument("--seed", type=int, default=1)
    demos.add_argument("--out", type=Path, required=True)
    demos.set_defaults(handler=cmd_demos)

    fitp = subparsers.add_parser("fit", help="learn a reward from WORLD.npz + DEMOS.npz")
    fitp.add_argument("--world", type=Path, required=True)
    fitp.add_argument("--demos", type=Path, required=True)
    fitp.add_argument("--algorithm", choices=list(ALGORITHMS), default="lirl")
    fitp.add_argument("--seed", type=int, default=0)
    fitp.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="algorithm option, e.g. restarts=0 or max_inducing=256 (repeatable)",
    )
    fitp.add_argument("--out", type=Path, required=True)
    fitp.add_argument("--json", action="store_true", help="print a JSON summary")
    fitp.set_defaults(handler=cmd_fit)

    evd = subparsers.add_parser("evd", help="expected value difference of a REWARD.npy")
    evd.add_argument("--world", type=Path, required=True)
    evd.add_argument("--reward", type=Path, required=True)
    evd.add_argument("--json", action="store_true")
    evd.set_defaults(handler=cmd_evd)


def cmd_world(args: argparse.Namespace) -> int:
    try:
        world = ObjectWorld.generate(
            args.size, args.colors, args.seed, args.determinism, args.discount
        )
    except ValueError as error:
        raise CommandError(str(error)) from error
    lio.save_world(args.out, lio.world_arrays(world, args.features))
    print(
        f"wrote {args.out}: {args.size}x{args.size} objectworld, {len(world.objects)} objects, "
        f"{world.features(args.features).shape[1]} {args.features} features"
    )
    return 0


def cmd_demos(args: argparse.Namespace) -> int:
    if args.count < 0 or args.length <= 0:
        raise CommandError("--count must be >= 0 and --length > 0")
    if not 0.0 <= args.negative_fraction <= 1.0:
        raise CommandError("--negative-fraction must lie in [0, 1]")
    if not -1.0 <= args.proficiency <= 1.0:
        raise CommandError("--proficiency must lie in [-1, 1]")
    problem = _load_world(args.world, need_true_reward=True)
    rng = np.random.default_rng(args.seed)
    negatives = int(round(args.negative_fraction * args.count))
    demos = sample_demonstrations(
        problem.mdp, problem.true_reward, args.count - negatives, args.length, args.proficiency, rng
    ) + sample_demonstrations(problem.mdp, problem.true_reward, negatives, args.length, -1.0, rng)
    lio.save_demonstrations(args.out, demos)
    print(
        f"wrote {args.out}: {len(demos)} demonstrations of {args.length} steps "
        f"({args.count - negatives} at proficiency {args.proficiency:g}, {negatives} at -1)"
    )
    return 0


def _load_world(path: Path, need_true_reward: bool = False) -> lio.TabularProblem:
    try:
        return lio.load_world(path, need_true_reward=need_true_reward)
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error


def cmd_fit(args: argparse.Namespace) -> int:
    problem = _load_world(args.world)
    try:
        demos = lio.load_demonstrations(args.demos, problem.mdp)
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error
    counts = DemonstrationCounts.from_demonstrations(
        demos, problem.mdp.n_states, problem.mdp.n_actions, problem.mdp.discount
    )
    options = fit_options(args.option, args.algorithm)
    try:
        result = fit(
            args.algorithm, problem.mdp, problem.features, counts, seed=args.seed, **options
        )
    except (ValueError, TypeError, FloatingPointError) as error:
        raise CommandError(f"{args.algorithm}: {error}") from error
    np.save(args.out, result.reward)
    used = int(result.info.get("demonstrations_used", counts.total))
    summary: dict[str, Any] = {
        "algorithm": result.algorithm,
        "demonstrations": counts.total,
        "demonstrations_used": used,
        "seconds": round(result.seconds, 4),
        "iterations": result.iterations,
        "objective": result.objective,
        "converged": result.converged,
        "out": str(args.out),
    }
    if problem.true_reward is not None:
        summary["evd"] = expected_value_difference(
            problem.mdp, problem.true_reward, result.reward
        ).hard
    if args.json:
        print(json.dumps(summary))
        return 0
    if used < counts.total:
        print(
            f"{result.algorithm}: using {used} of {counts.total} demonstrations "
            f"({'proficiency 1 only' if result.algorithm == 'gpirl' else 'positive only'})"
        )
    line = (
        f"{result.algorithm}: fitted in {result.seconds:.2f} s, {result.iterations} iterations, "
        f"objective {result.objective:.4g}{'' if result.converged else ' (not converged)'}"
    )
    if "evd" in summary:
        line += f", EVD {summary['evd']:.4g}"
    print(line + f"; wrote {args.out}")
    return 0


def cmd_evd(args: argparse.Namespace) -> int:
    problem = _load_world(args.world, need_true_reward=True)
    try:
        reward = lio.load_reward(args.reward, problem.mdp.n_states)
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error
    result = expected_value_difference(problem.mdp, problem.true_reward, reward)
    if args.json:
        json.dump(
            {
                "evd": result.hard,
                "evd_soft": result.soft,
                "optimal_value": result.optimal_value,
                "learned_value": result.learned_value,
            },
            sys.stdout,
        )
        print()
    else:
        print(f"{result.hard:.6g}")
    return 0
