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
    from lirl_ros.nodes.replay_options import (  # no rclpy at parse time
        EVALUATE_HOLDOUT,
        add_offline_arguments,
        add_replay_arguments,
    )

    add_replay_arguments(replay)
    replay.add_argument("more_bags", nargs="*", type=Path, metavar="BAG",
                        help="more bags, --offline only: one joint fit over every bag's worlds")
    add_offline_arguments(replay)
    replay.add_argument("--joint", action="store_true",
                        help="--offline: one fit over all the worlds (maps) of the bags, a cost "
                        "map each (implied by several bags; docs/maps.md, 'Learning from "
                        "several maps')")
    replay.add_argument("--cluster", default=None, metavar="ADDRESS",
                        help="a joint fit's per-world likelihood terms on the workers of an "
                        "existing Dask distributed cluster (its scheduler's address, e.g. "
                        "tcp://10.0.0.5:8786), the reward model here (docs/maps.md)")
    replay.set_defaults(handler=cmd_replay)

    evaluate = subparsers.add_parser(
        "evaluate",
        help="judge a learned cost map without a true reward: hold drives of a bag out",
        description=(
            "Offline replay of a bag's drives on its map (as lirl replay --offline --world "
            "map) with --holdout of them kept out of learning; a planner then routes on the "
            "learned cost map between each held-out drive's start and end, and the report says "
            "how well the routes agree with what was driven (share of the drive within one "
            "cell of the planned route, length ratio, held-out likelihood; the regret ratio "
            "where the bag has a true reward). Writes --out as replay does, with holdout.png."
        ),
    )
    evaluate.add_argument("bag", type=Path, metavar="BAG", help="bag directory (or its .mcap)")
    evaluate.add_argument("--topics", nargs="+", metavar="TOPIC", default=None,
                          help="only these topics (default: every topic in the bag)")
    evaluate.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                          help="progress bar (default on)")
    add_offline_arguments(evaluate, evaluate=True)
    evaluate.set_defaults(handler=cmd_evaluate, world_source="map", clock=False,
                          keep_alive=False, offline=True, holdout=EVALUATE_HOLDOUT)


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
                "changed_definition": t.changed,  # "" when recorded with today's definition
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
    if args.more_bags or args.joint or args.cluster:
        raise CommandError("several bags, --joint or --cluster: replay --offline only")
    from lirl_ros.nodes.replay import run_replay

    return run_replay(args, prog="lirl")


def cmd_evaluate(args: argparse.Namespace) -> int:
    if not 0.0 < args.holdout < 1.0:
        raise CommandError(f"--holdout must lie in (0, 1) to evaluate, got {args.holdout}")
    return _replay_offline(args, evaluating=True)


def _path_topics(pairs: list[str], flag: str = "--path-topic") -> dict[str, float]:
    """--path-topic (or --pose-topic) TOPIC=PROFICIENCY pairs, proficiencies in [-1, 1]."""
    topics: dict[str, float] = {}
    for pair in pairs:
        topic, sep, text = pair.rpartition("=")
        try:
            proficiency = float(text)
        except ValueError:
            proficiency = float("nan")
        if not sep or not topic or not -1.0 <= proficiency <= 1.0:
            raise CommandError(f"{flag} expects TOPIC=PROFICIENCY with a proficiency in "
                               f"[-1, 1], got {pair!r}")
        if topic in topics:
            raise CommandError(f"{flag} {topic} given twice")
        topics[topic] = proficiency
    return topics


def _offline_options(args: argparse.Namespace) -> Any:
    """The OfflineOptions the --offline arguments ask for (CommandError for a bad value)."""
    from lirl_ros.core.config import settings_from_args
    from lirl_ros.core.online.config import LearnerConfig, options_text
    from lirl_ros.nodes.replay_options import OFFLINE_DEFAULTS
    from lirl_ros.runs.replay_offline import OfflineOptions

    if args.clock or args.keep_alive:
        raise CommandError("--clock and --keep-alive apply to DDS replay, not --offline")
    algorithm = getattr(args, "algorithm", "lirl")
    base = {**OFFLINE_DEFAULTS, "options": options_text(fit_options(args.option, algorithm))}
    try:
        learner = settings_from_args(args, LearnerConfig, base)
    except ValueError as error:
        raise CommandError(str(error)) from error
    if not learner.is_map and (learner.map.feature_topics or args.path_topic
                               or args.pose_topic):
        raise CommandError("--feature-topics, --path-topic and --pose-topic need --world map")
    if args.no_refit:
        learner = learner.replace(refit_every_n=0)
    return OfflineOptions(learner=learner, final_refit=not args.no_refit, topics=args.topics,
                          map_topic=args.map_topic, path_topics=_path_topics(args.path_topic),
                          pose_topics=_path_topics(args.pose_topic, "--pose-topic"),
                          goal_topic=args.goal_topic)


def _replay_offline(args: argparse.Namespace, evaluating: bool = False) -> int:
    from lirl_ros.bags import BagError
    from lirl_ros.bags.layout import bag_name as name_of
    from lirl_ros.runs.replay_offline import (
        EvdRow,
        OfflineReplayError,
        replay_offline,
        write_outputs,
    )

    options = _offline_options(args)
    if not evaluating and (args.more_bags or args.joint):
        return _replay_joint(args, options)
    if getattr(args, "cluster", None):
        raise CommandError("--cluster runs a joint fit's worlds on a cluster: give several "
                           "bags or --joint")
    try:
        bag_name = name_of(args.bag)
    except BagError as error:
        raise CommandError(str(error)) from error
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
        written = write_outputs(result, out, options.learner.algorithm, bag_name,
                                plots=not args.no_plot)
    except OSError as error:
        raise write_error(out, error) from error
    print(result.summary())
    for path in written:
        print(f"wrote {path}")
    if result.rows and not any(row.ok for row in result.rows):
        print(f"lirl: error: every refit failed ({len(result.rows)}): {result.rows[-1].message}",
              file=sys.stderr)
        return 1
    if evaluating and result.holdout is None:
        print(f"lirl: error: nothing to evaluate: {len(result.held_out)} drive pieces held out "
              "and judged none (a bag with drives on a map: --path-topic or --pose-topic)",
              file=sys.stderr)
        return 1
    return 0


def _replay_joint(args: argparse.Namespace, options: Any) -> int:
    """Several bags (or a bag's several maps): one fit over all their worlds."""
    from lirl_ros.bags import BagError
    from lirl_ros.bags.layout import bag_name as name_of
    from lirl_ros.commands.bench import check_cluster
    from lirl_ros.runs.replay_joint import replay_joint, write_joint_outputs
    from lirl_ros.runs.replay_offline import OfflineReplayError
    from lirl_ros.runs.table2 import ClusterError

    check_cluster(args.cluster)
    if options.learner.validation.select != "objective":
        raise CommandError("--select chooses among one world's refits; a joint fit is one fit "
                           "(leave --select at objective)")
    bags = [args.bag, *args.more_bags]
    try:
        out = args.out or Path("out") / f"joint-{name_of(args.bag)}"
    except BagError as error:
        raise CommandError(str(error)) from error
    check_output_dir(out)
    try:
        result = replay_joint(bags, options, progress=args.progress is not False,
                              cluster=args.cluster)
    except (BagError, OfflineReplayError, ClusterError) as error:
        raise CommandError(str(error)) from error
    try:
        written = write_joint_outputs(result, out)
    except OSError as error:
        raise write_error(out, error) from error
    print(result.summary())
    for path in written:
        print(f"wrote {path}")
    if not result.ok:
        print(f"lirl: error: the joint fit failed: {result.message}", file=sys.stderr)
        return 1
    return 0
