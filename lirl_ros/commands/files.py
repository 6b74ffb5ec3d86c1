"""`lirl world`, `lirl demos`, `lirl fit`, `lirl evd`, `lirl export`: the core on files, for any
tabular MDP (a map world's: blocked cells never start a demonstration or an EVD)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.commands import (
    CommandError,
    check_output_dir,
    check_output_file,
    fit_options,
    write_error,
)
from lirl_ros.core import (
    ALGORITHMS,
    DemonstrationCounts,
    ObjectWorld,
    expected_value_difference,
    fit,
    sample_demonstrations,
)
from lirl_ros.core.algorithms.registry import fit_inputs
from lirl_ros.core.io import files as lio
from lirl_ros.core.worlds import mapio
from lirl_ros.core.worlds.limits import (
    MAX_GRID_CELLS,
    MAX_LEARNER_MAP_CELLS,
    MAX_OBJECTWORLD_COLORS,
    MAX_WORLD_FILE_OBJECTWORLD_SIDE,
)
from lirl_ros.core.worlds.mapgen import MAP_KINDS, generate_map
from lirl_ros.core.worlds.mapworld import DEFAULT_DISTANCE_BINS, DEFAULT_MOVES
from lirl_ros.core.worlds.world import start_distribution


def register(subparsers: argparse._SubParsersAction) -> None:
    world = subparsers.add_parser("world", help="write a WORLD.npz (objectworld, map, mapgen)")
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

    _map_world_parser(world_kinds)

    mapgen = world_kinds.add_parser("mapgen", help="a generated map with a hidden true reward")
    mapgen.add_argument("--kind", choices=list(MAP_KINDS), default="rooms")
    mapgen.add_argument("--width", type=int, default=64)
    mapgen.add_argument("--height", type=int, default=64)
    mapgen.add_argument("--seed", type=int, default=0)
    mapgen.add_argument("--resolution", type=float, default=0.1)
    _motion_arguments(mapgen)
    mapgen.add_argument("--out", type=Path, required=True)
    mapgen.set_defaults(handler=cmd_world_mapgen)

    export = subparsers.add_parser(
        "export", help="a REWARD.npy as a map_server cost map (YAML + PGM) for Nav2"
    )
    export.add_argument("reward", type=Path, metavar="REWARD.npy")
    export.add_argument("--world", type=Path, required=True)
    export.add_argument("--out", type=Path, required=True, metavar="DIR")
    export.add_argument("--name", default="lirl_cost")
    export.add_argument("--free-reward", type=float, default=None, metavar="R",
                        help="rewards at or above R are free space (cost 0): the free_reward "
                        "of the fit's summary; default the best reward")
    export.set_defaults(handler=cmd_export)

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
    fitp.add_argument("--init", type=Path, default=None, metavar="MODEL",
                      help="continue from a saved fit: a model.npz (or the directory the "
                      "learner's ~/save wrote) of the same algorithm family and features")
    fitp.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="algorithm option, e.g. restarts=0 or max_inducing=256 (repeatable)",
    )
    fitp.add_argument("--out", type=Path, required=True)
    fitp.add_argument("--model", type=Path, default=None, metavar="MODEL.npz",
                      help="also write the fitted model with the world's feature names, for "
                      "`lirl apply` and --init (LIRL, GPIRL and the linear baselines)")
    fitp.add_argument("--json", action="store_true", help="print a JSON summary")
    fitp.add_argument(
        "--summary", type=Path, metavar="FILE.json",
        help="write the fit's summary (EVD with a true reward, seconds, iterations, estimated "
        "proficiencies by demonstrator) as JSON",
    )
    fitp.set_defaults(handler=cmd_fit)

    evd = subparsers.add_parser("evd", help="expected value difference of a REWARD.npy")
    evd.add_argument("--world", type=Path, required=True)
    evd.add_argument("--reward", type=Path, required=True)
    evd.add_argument("--json", action="store_true")
    evd.set_defaults(handler=cmd_evd)


def _save_world(path: Path, arrays: dict[str, np.ndarray]) -> None:
    try:
        lio.save_world(path, arrays)
    except OSError as error:
        raise write_error(path, error) from error


def cmd_world(args: argparse.Namespace) -> int:
    if not 2 <= args.size <= MAX_WORLD_FILE_OBJECTWORLD_SIDE:
        raise CommandError(f"--size must lie in 2..{MAX_WORLD_FILE_OBJECTWORLD_SIDE}, "
                           f"got {args.size}")
    if not 2 <= args.colors <= MAX_OBJECTWORLD_COLORS:
        raise CommandError(f"--colors must lie in 2..{MAX_OBJECTWORLD_COLORS}, got {args.colors}")
    check_output_file(args.out)
    try:
        world = ObjectWorld.generate(
            args.size, args.colors, args.seed, args.determinism, args.discount
        )
    except ValueError as error:
        raise CommandError(str(error)) from error
    _save_world(args.out, lio.world_arrays(world, args.features))
    print(
        f"wrote {args.out}: {args.size}x{args.size} objectworld, {len(world.objects)} objects, "
        f"{world.features(args.features).shape[1]} {args.features} features"
    )
    return 0


def _map_world_parser(world_kinds: argparse._SubParsersAction) -> None:
    """`lirl world map`: a map_server map and its layers as a WORLD.npz."""
    map_world = world_kinds.add_parser(
        "map", help="a map_server map (YAML + image) and feature layer images"
    )
    map_world.add_argument("--map", type=Path, required=True, metavar="MAP.yaml")
    map_world.add_argument(
        "--layer", action="append", default=[], metavar="NAME=IMAGE",
        help="a feature layer image of the map's size (value = pixel / 255; repeatable)",
    )
    _motion_arguments(map_world)
    map_world.add_argument("--occupied-threshold", type=int, default=65)
    map_world.add_argument("--unknown-is-free", action="store_true")
    map_world.add_argument(
        "--cell-size", type=float, default=None, metavar="METRES",
        help="learn on cells of this size, a whole multiple of the map's resolution (default "
        "the map's own); `lirl export` writes the cost map back in the map's geometry",
    )
    map_world.add_argument(
        "--max-map-cells", type=int, default=None, metavar="N",
        help=f"largest grid of learning cells built (default {MAX_LEARNER_MAP_CELLS}, the "
        f"learner's; at most {MAX_GRID_CELLS}): a map's own 3 cm cells need more",
    )
    map_world.add_argument("--out", type=Path, required=True)
    map_world.set_defaults(handler=cmd_world_map)


def _motion_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--determinism", type=float, default=0.7)
    parser.add_argument("--discount", type=float, default=0.9)
    parser.add_argument("--distance-bins", type=int, default=DEFAULT_DISTANCE_BINS)
    parser.add_argument("--moves", type=int, default=DEFAULT_MOVES, choices=(4, 8),
                        help="grid moves: 4 along the axes, 8 with diagonals (sqrt 2 long)")


def _describe(world: Any) -> str:
    g = world.geometry
    return (
        f"{g.width}x{g.height} map at {g.resolution:g} m, {int(world.blocked.sum())} blocked "
        f"cells, {world.feature_matrix.shape[1]} features, id {world.world_id}"
    )


def cmd_world_map(args: argparse.Namespace) -> int:
    layers: dict[str, Path] = {}
    for pair in args.layer:
        name, sep, image = pair.partition("=")
        if not sep or not name or not image:
            raise CommandError(f"--layer {pair!r}: expected NAME=IMAGE")
        if name in layers:
            raise CommandError(f"--layer {name!r} given twice")
        layers[name] = Path(image)
    if args.max_map_cells is not None and not 1 <= args.max_map_cells <= MAX_GRID_CELLS:
        raise CommandError(f"--max-map-cells must lie in 1..{MAX_GRID_CELLS}, got "
                           f"{args.max_map_cells}")
    check_output_file(args.out)
    try:
        world = mapio.load_map_world(
            args.map, layers, args.cell_size, max_cells=args.max_map_cells,
            determinism=args.determinism, discount=args.discount,
            occupied_threshold=args.occupied_threshold, unknown_is_free=args.unknown_is_free,
            distance_bins=args.distance_bins, moves=args.moves, cell_size_flag="--cell-size",
        )
    except ValueError as error:  # FileFormatError included
        raise CommandError(str(error)) from error
    _save_world(args.out, lio.world_arrays(world))
    print(f"wrote {args.out}: {_describe(world)}")
    return 0


def cmd_world_mapgen(args: argparse.Namespace) -> int:
    check_output_file(args.out)
    try:
        world = generate_map(
            args.width, args.height, args.seed, args.kind, args.resolution,
            determinism=args.determinism, discount=args.discount,
            distance_bins=args.distance_bins, moves=args.moves,
        )
    except ValueError as error:
        raise CommandError(str(error)) from error
    _save_world(args.out, lio.world_arrays(world))
    print(f"wrote {args.out}: {args.kind} {_describe(world)}, true reward included")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    check_output_dir(args.out)
    problem = _load_world(args.world)
    try:
        reward = lio.load_reward(args.reward, problem.n_states)
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error
    try:
        written = mapio.export_costmap(reward, problem, args.out, args.name,
                                       free_reward=args.free_reward)
    except (ValueError, OSError) as error:
        raise CommandError(f"{args.out}: {error}") from error
    print(f"wrote {written} and {written.with_suffix('.pgm')}")
    return 0


def cmd_demos(args: argparse.Namespace) -> int:
    if args.count < 0 or args.length <= 0:
        raise CommandError("--count must be >= 0 and --length > 0")
    if not 0.0 <= args.negative_fraction <= 1.0:
        raise CommandError("--negative-fraction must lie in [0, 1]")
    if not -1.0 <= args.proficiency <= 1.0:
        raise CommandError("--proficiency must lie in [-1, 1]")
    check_output_file(args.out)
    problem = _load_world(args.world, need_true_reward=True)
    rng = np.random.default_rng(args.seed)
    negatives = int(round(args.negative_fraction * args.count))
    # Free cells only on a map; without blocked cells the sampler's own uniform start (its
    # random stream, hence the files it wrote before, unchanged).
    start = None if problem.blocked is None else start_distribution(problem)
    demos = sample_demonstrations(
        problem.mdp, problem.true_reward, args.count - negatives, args.length, args.proficiency,
        rng, start=start,
    ) + sample_demonstrations(
        problem.mdp, problem.true_reward, negatives, args.length, -1.0, rng, start=start
    )
    try:
        lio.save_demonstrations(args.out, demos)
    except OSError as error:
        raise write_error(args.out, error) from error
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


def _initial_fit(path: Path, algorithm: str, n_features: int) -> Any:
    """The saved fit --init names, checked against the algorithm and the world's features."""
    from lirl_ros.core.algorithms.lirl import LIRLModel
    from lirl_ros.core.online.storage import load_fit

    try:
        init = load_fit(path)
    except lio.FileFormatError as error:
        raise CommandError(f"--init: {error}") from error
    gp = isinstance(init.model, LIRLModel)
    if gp != (algorithm in ("lirl", "gpirl")):
        raise CommandError(f"--init: {path} holds a {init.algorithm} fit, which cannot start "
                           f"{algorithm}")
    have = init.model.inducing_features.shape[1] if gp else init.model.weights.shape[0]
    if have != n_features:
        raise CommandError(f"--init: {path} was fitted on {have} features, the world has "
                           f"{n_features}")
    return init


def _save_model(result: Any, path: Path, problem: lio.TabularProblem) -> None:
    """--model: the fit's model.npz, or an error for a per-state reward (nothing to apply)."""
    from lirl_ros.core.online.storage import save_fit

    try:
        saved = save_fit(result, path, problem)
    except OSError as error:
        raise write_error(path, error, "--model") from error
    if not saved:
        raise CommandError(f"--model: {result.algorithm} learns a per-state reward, no model "
                           "to save (--out was written)")


def cmd_fit(args: argparse.Namespace) -> int:
    check_output_file(args.out)
    for path, option in ((args.summary, "--summary"), (args.model, "--model")):
        if path is not None:
            check_output_file(path, option)
    options = fit_options(args.option, args.algorithm)
    problem = _load_world(args.world)
    try:
        demos = lio.load_demonstrations(
            args.demos, problem.mdp,
            allow_unlabelled=fit_inputs(args.algorithm, options).accepts_unlabelled,
        )
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error
    counts = DemonstrationCounts.from_demonstrations(
        demos, problem.mdp.n_states, problem.mdp.n_actions, problem.mdp.discount
    )
    if args.init is not None:
        options["init"] = _initial_fit(args.init, args.algorithm, problem.features.shape[1])
    try:
        result = fit(
            args.algorithm, problem.mdp, problem.features, counts, seed=args.seed, **options
        )
    except (ValueError, TypeError, FloatingPointError) as error:
        raise CommandError(f"{args.algorithm}: {error}") from error
    try:
        np.save(args.out, result.reward)
    except OSError as error:
        raise write_error(args.out, error) from error
    if args.model is not None:
        _save_model(result, args.model, problem)
    used = int(result.info.get("demonstrations_used", counts.total))
    summary: dict[str, Any] = {
        "algorithm": result.algorithm,
        "demonstrations": counts.total,
        "demonstrations_used": used,
        "seconds": round(result.seconds, 4),
        "iterations": result.iterations,
        "objective": result.objective,
        "converged": result.converged,
        "free_reward": result.free_reward,
        "out": str(args.out),
    }
    if problem.true_reward is not None:
        summary["evd"] = expected_value_difference(
            problem.mdp, problem.true_reward, result.reward, start=start_distribution(problem)
        ).hard
    if "proficiency_estimates" in result.info:
        summary["proficiency_estimates"] = result.info["proficiency_estimates"]
    if args.summary is not None:
        try:
            args.summary.write_text(json.dumps(summary, indent=1) + "\n")
        except OSError as error:
            raise write_error(args.summary, error, "--summary") from error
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
    result = expected_value_difference(
        problem.mdp, problem.true_reward, reward, start=start_distribution(problem)
    )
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
