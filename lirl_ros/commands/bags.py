"""`lirl bag info|repair` and `lirl replay`: recorded sessions, over DDS or offline.

Bags that cannot be used at all (missing, not a bag, still being recorded, no world for an
offline replay) are a CommandError: one line on stderr, exit status 2. Damage inside a bag is
not: an unfinished recording is read from a repaired temporary copy (the bag itself is left as
it is), undecodable topics and messages are skipped and counted, and demonstrations the learner
rejects are counted by reason, while the rest is replayed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from lirl_ros.commands import CommandError, check_output_dir, fit_options, write_error


def register(subparsers: argparse._SubParsersAction) -> None:
    bag = subparsers.add_parser("bag", help="inspect or repair a recorded bag")
    actions = bag.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="topics, types, counts, QoS and time range of a bag")
    info.add_argument("bag", type=Path, metavar="DIR")
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.set_defaults(handler=cmd_info)
    repair = actions.add_parser(
        "repair",
        help="recover an unfinished recording (recorder killed) into a finished bag",
        description=(
            "Keeps every complete MCAP chunk and rewrites the bag with summary, footer and "
            "metadata.yaml. In place by default (the originals move to DIR/unrepaired-<time>/); "
            "--output writes the repaired bag elsewhere and leaves DIR untouched."
        ),
    )
    repair.add_argument("bag", type=Path, metavar="DIR")
    repair.add_argument("--output", type=Path, default=None, metavar="OUT",
                        help="write the repaired bag here (must not exist)")
    repair.add_argument("--force", action="store_true", help="rewrite even a finished bag")
    repair.set_defaults(handler=cmd_repair)

    from lirl_ros.core.algorithms.registry import ALGORITHMS

    replay = subparsers.add_parser(
        "replay",
        help="publish a bag over DDS, or feed it straight into the learner (--offline)",
        description=(
            "Over DDS (default): publishes the recorded topics in recorded order with their "
            "recorded QoS (latched topics latched), at --rate. --offline: no DDS; feeds the "
            "bag's world and demonstrations into the learner core deterministically, refitting "
            "every --refit-every demonstrations and at the end, and writes evd.csv, evd.png "
            "and reward.npy into --out."
        ),
    )
    from lirl_ros.nodes.replay_options import add_replay_arguments  # no rclpy at parse time

    add_replay_arguments(replay)
    offline = replay.add_argument_group("offline replay (--offline)")
    offline.add_argument("--offline", action="store_true",
                         help="no DDS: straight into the learner core, deterministic")
    offline.add_argument("--algorithm", choices=list(ALGORITHMS), default="lirl")
    offline.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                         help="algorithm option, e.g. scheme=single (repeatable)")
    offline.add_argument("--seed", type=int, default=0, help="seed of the fits (default 0)")
    offline.add_argument("--refit-every", type=int, default=16, metavar="N",
                         help="refit after N accepted demonstrations (default 16; 0 = only at "
                         "the end)")
    offline.add_argument("--no-early-refits", action="store_true",
                         help="no refits at 1, 2, 4, ... demonstrations up to --refit-every "
                         "(the learner node's early_refits:=false)")
    offline.add_argument("--no-refit", action="store_true",
                         help="no fits at all: validate and count only (ingestion speed)")
    offline.add_argument("--no-warm-start", action="store_true",
                         help="fit every refit from scratch")
    offline.add_argument("--out", type=Path, default=None,
                         help="where evd.csv, evd.png and reward.npy go "
                         "(default out/replay-<bag name>)")
    offline.add_argument("--no-plot", action="store_true", help="skip the figures")
    maps = replay.add_argument_group("offline replay of map worlds (--offline --world map)")
    maps.add_argument("--world", choices=["objectworld", "map"], default="objectworld",
                      help="where the world comes from: ObjectWorld messages (default) or a "
                      "map (nav_msgs/OccupancyGrid) with feature layers")
    maps.add_argument("--map-topic", default="/map", help="the map's topic (default /map)")
    maps.add_argument("--feature-topics", nargs="*", default=[], metavar="TOPIC",
                      help="OccupancyGrid layers of the map's geometry (value / 100)")
    maps.add_argument("--path-topic", action="append", default=[], metavar="TOPIC=PROFICIENCY",
                      help="a nav_msgs/Path topic of drives and their proficiency, e.g. "
                      "/good_drives=1.0 (repeatable); PathDemonstration topics are used anyway")
    maps.add_argument("--determinism", type=float, default=0.7)
    maps.add_argument("--discount", type=float, default=0.9)
    maps.add_argument("--occupied-threshold", type=int, default=65)
    maps.add_argument("--unknown-is-free", action="store_true")
    maps.add_argument("--min-path-steps", type=int, default=2,
                      help="shorter pieces of a cut drive are dropped (default 2)")
    replay.set_defaults(handler=cmd_replay)


# ------------------------------------------------------------------------------ bag info/repair
def cmd_info(args: argparse.Namespace) -> int:
    from lirl_ros.bags import BagError, bag_info

    try:
        info = bag_info(args.bag)
    except BagError as error:
        raise CommandError(str(error)) from error
    if args.json:
        print(json.dumps(_info_json(info), indent=2))
    else:
        print(info)
    return 0


def _info_json(info: Any) -> dict[str, Any]:
    return {
        "path": str(info.path),
        "files": info.files,
        "size_bytes": info.size_bytes,
        "storage": info.storage,
        "message_count": info.message_count,
        "start_ns": info.start_ns,
        "end_ns": info.end_ns,
        "duration_ns": info.duration_ns,
        "damage": info.damage,
        "chunk_crcs": info.crc,
        "topics": {
            name: {
                "type": t.msgtype,
                "count": t.count,
                "serialization_format": t.serialization_format,
                "qos": [q.__dict__ for q in t.qos],
                "problem": t.problem,
                "lost": t.lost,
            }
            for name, t in info.topics.items()
        },
    }


def cmd_repair(args: argparse.Namespace) -> int:
    from lirl_ros.bags import BagError, repair_bag

    try:
        report = repair_bag(args.bag, output=args.output, force=args.force)
    except BagError as error:
        raise CommandError(str(error)) from error
    print(report)
    return 0


# ---------------------------------------------------------------------------------- replay
def cmd_replay(args: argparse.Namespace) -> int:
    if args.offline:
        return _replay_offline(args)
    from lirl_ros.nodes.replay import run_replay

    return run_replay(args, prog="lirl")


def _path_topics(pairs: list[str]) -> dict[str, float]:
    """--path-topic TOPIC=PROFICIENCY pairs, proficiencies in [-1, 1]."""
    topics: dict[str, float] = {}
    for pair in pairs:
        topic, sep, text = pair.rpartition("=")
        try:
            proficiency = float(text)
        except ValueError:
            proficiency = float("nan")
        if not sep or not topic or not -1.0 <= proficiency <= 1.0:
            raise CommandError(f"--path-topic expects TOPIC=PROFICIENCY with a proficiency in "
                               f"[-1, 1], got {pair!r}")
        topics[topic] = proficiency
    return topics


def _replay_offline(args: argparse.Namespace) -> int:
    from lirl_ros.bags import BagError
    from lirl_ros.core.worlds.mapinput import MapSpec
    from lirl_ros.runs.replay_offline import (
        EvdRow,
        OfflineOptions,
        OfflineReplayError,
        replay_offline,
        write_outputs,
    )

    if args.clock or args.keep_alive:
        raise CommandError("--clock and --keep-alive apply to DDS replay, not --offline")
    if args.world != "map" and (args.feature_topics or args.path_topic):
        raise CommandError("--feature-topics and --path-topic need --world map")
    if not 0.0 <= args.determinism <= 1.0 or not 0.0 <= args.discount < 1.0:
        raise CommandError("--determinism must lie in [0, 1] and --discount in [0, 1)")
    options = OfflineOptions(
        algorithm=args.algorithm, options=fit_options(args.option, args.algorithm), seed=args.seed,
        warm_start=not args.no_warm_start, topics=args.topics,
        refit_every=0 if args.no_refit else args.refit_every, final_refit=not args.no_refit,
        early_refits=not args.no_early_refits,
        world=args.world, map_topic=args.map_topic,
        feature_topics=tuple(args.feature_topics), path_topics=_path_topics(args.path_topic),
        map_spec=MapSpec((), args.determinism, args.discount, args.occupied_threshold,
                         args.unknown_is_free, max(1, args.min_path_steps)),
    )
    bag_name = Path(args.bag).resolve().name
    if bag_name.endswith(".mcap"):
        bag_name = Path(args.bag).resolve().parent.name
    out = args.out or Path("out") / f"replay-{bag_name}"
    check_output_dir(out)  # before the replay, not after it
    progress = args.progress is not False

    def on_refit(row: EvdRow) -> None:
        line = (f"  {row.demonstrations:5d} demos  EVD {row.evd:.4g} (soft {row.evd_soft:.4g})  "
                f"fit {row.fit_seconds:.2f} s" if row.ok else
                f"  {row.demonstrations:5d} demos  refit failed: {row.message}")
        if progress:
            from tqdm import tqdm

            tqdm.write(line, file=sys.stdout)
        else:
            print(line, flush=True)

    try:
        result = replay_offline(args.bag, options, on_refit=on_refit, progress=progress)
    except (BagError, OfflineReplayError) as error:
        raise CommandError(str(error)) from error
    if result.note:
        print(result.note, file=sys.stderr)
    try:
        written = write_outputs(result, out, args.algorithm, bag_name, plots=not args.no_plot)
    except OSError as error:
        raise write_error(out, error) from error
    print(result.summary())
    for path in written:
        print(f"wrote {path}")
    if result.rows and not any(row.ok for row in result.rows):
        print(f"lirl: error: every refit failed ({len(result.rows)}): {result.rows[-1].message}",
              file=sys.stderr)
        return 1
    return 0
