"""`lirl apply`: a saved model (model.npz) on another world, its features matched by name."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from lirl_ros.commands import CommandError, check_output_dir, write_error
from lirl_ros.core.algorithms.transfer import FAR_VARIANCE, apply_model, reward_on_map
from lirl_ros.core.io import files as lio
from lirl_ros.core.online.storage import load_model
from lirl_ros.core.worlds.mapio import export_costmap
from lirl_ros.runs.outputs import write_json


def register(subparsers: argparse._SubParsersAction) -> None:
    apply = subparsers.add_parser(
        "apply", help="a model.npz (offline replay's --out, ~/save, lirl fit --model) on "
        "another WORLD.npz: reward, variance and cost map there",
    )
    apply.add_argument("model", type=Path, metavar="MODEL.npz",
                       help="a model.npz, or the directory holding one")
    apply.add_argument("--world", type=Path, required=True, metavar="WORLD.npz")
    apply.add_argument("--out", type=Path, required=True, metavar="DIR")
    apply.add_argument("--name", default="costmap", help="the cost map's name (NAME.yaml + .pgm)")
    apply.add_argument("--map-cells", choices=("predicted", "drawn"), default="predicted",
                       help="on a world pooled from a finer map: each map cell's cost from the "
                       "model at its own features (the learner's predict_map_cells), or its "
                       "learning cell's drawn on it")
    apply.set_defaults(handler=cmd_apply)


def cmd_apply(args: argparse.Namespace) -> int:
    check_output_dir(args.out)
    try:
        saved = load_model(args.model)
        world = lio.load_world(args.world)
    except lio.FileFormatError as error:
        raise CommandError(str(error)) from error
    try:
        applied = apply_model(saved.fit, saved.feature_names, saved.feature_ranges, world,
                              model=str(args.model), world_name=str(args.world))
    except ValueError as error:
        raise CommandError(str(error)) from error
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [out / "reward.npy"]
        np.save(written[0], applied.reward)
        if applied.variance is not None:
            written.append(out / "variance.npy")
            np.save(written[-1], applied.variance)
        on_map = reward_on_map(world, applied.reward, saved.fit,
                               predict=args.map_cells == "predicted",
                               feature_names=saved.feature_names,
                               trained_ranges=saved.feature_ranges)
        written.append(export_costmap(applied.reward, world, out, args.name,
                                      on_map.reward if on_map.how == "predicted" else None,
                                      saved.fit.free_reward))
        written.append(written[-1].with_suffix(".pgm"))
        written.append(write_json({
            "model": str(args.model), "world": str(args.world), "world_id": world.world_id,
            "algorithm": saved.fit.algorithm,
            "features": dict(zip(saved.feature_names or (), applied.columns.tolist())),
            "far_share": applied.far_share if applied.variance is not None else None,
            "far_variance": FAR_VARIANCE, "outside_range": applied.outside_range,
            "reward_range": [float(applied.reward.min()), float(applied.reward.max())],
            "cost_map_cells": on_map.how,
        }, out / "summary.json"))
    except OSError as error:
        raise write_error(out, error) from error
    print(f"{saved.fit.algorithm} model applied to {world.world_id}: {applied.summary()}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
