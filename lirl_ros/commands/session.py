"""`lirl session`: simulator, demonstrators and learner in one process over loopback DDS.

Live status on stderr (a tqdm line on a terminal, plain periodic lines otherwise); figures and
a JSON summary in --out; the session's recording (runs.session) in OUT/bag or --record DIR.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

from lirl_ros.commands import CommandError, check_output_dir, fit_options, write_error
from lirl_ros.core.config import add_setting_flags, flat_settings
from lirl_ros.runs.outputs import format_number

DEFAULT_DEMOS = 80
#: The objectworld session's defaults of the options whose map-session defaults differ
#: (runs.session.MAP_DEFAULTS holds those).
OBJECTWORLD_DEFAULTS = {"size": 16, "demos": DEFAULT_DEMOS, "length": 8, "rate": 8.0,
                        "refit_every": 8, "refit_period": 2.0}
#: nodes.foxglove_bridge.DEFAULT_PORT (not imported: rclpy loads only when a session runs).
FOXGLOVE_PORT = 8765
MAP_DEFAULTS = {"size": 32, "demos": 60, "length": 40, "rate": 6.0, "refit_every": 10,
                "refit_period": 0.0}
#: runs.session.ROBOT_LOG_DEFAULTS: a robot-log session's drives (without --demos or
#: --duration) and map resolution.
ROBOT_LOG_DEFAULTS = {"demos": 20, "resolution": 0.25}
#: The learner settings this command gives flags of its own (their defaults follow --world,
#: --seed is the world's too, --world is the simulator's kind); every other one is a flag
#: built from LearnerConfig.
OWN_LEARNER_FLAGS = ("algorithm", "options", "seed", "world_source", "refit_every_n",
                     "refit_period")


def _default_domain() -> int:
    try:
        return int(os.environ.get("ROS_DOMAIN_ID", "0"))
    except ValueError:
        return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    from lirl_ros.core.algorithms.registry import ALGORITHMS

    p = subparsers.add_parser(
        "session",
        help="simulator, expert and inverted demonstrators and the learner in one process",
        description=(
            "Runs objectworld_sim, an expert (proficiency 1) and an inverted (-1) demonstrator "
            "and the learner on one executor over DDS on loopback, until --demos "
            f"demonstrations (default {DEFAULT_DEMOS} when no --duration is given) or "
            "--duration seconds, then refits once more and writes reward.png, evd.png and "
            "summary.json into --out. With --world map: map_sim (a generated map with a hidden "
            "true reward), a good driver (+1, nav_msgs/Path on drives/good) and a bad driver "
            "(-1, PathDemonstration) instead, the learner learning on the map from the drives "
            f"(defaults: {MAP_DEFAULTS['size']}x{MAP_DEFAULTS['size']} rooms, "
            f"{MAP_DEFAULTS['demos']} drives of {MAP_DEFAULTS['length']} steps); with "
            "--robot-log the drivers are robots logging odom, amcl_pose, goal_pose and tf, and "
            "the learner cuts their pose streams into drives (docs/maps.md)."
        ),
    )
    p.add_argument("--world", choices=["objectworld", "map"], default="objectworld",
                   help="objectworld (default) or a generated map with drivers")
    p.add_argument("--map-kind", choices=["rooms", "terrain"], default="rooms",
                   help="generated map kind with --world map (default rooms)")
    p.add_argument("--robot-log", action="store_true",
                   help="with --world map: the drivers log like robots (good/odom and "
                   "bad/amcl_pose with their tf, goals on good/goal_pose and bad/goal_pose), "
                   "driving goal to goal at their own pace (--rate is not theirs); the learner "
                   "follows good/odom at +1 through TF and bad/amcl_pose at -1 (default "
                   f"{ROBOT_LOG_DEFAULTS['demos']} drives; map cells of "
                   f"{ROBOT_LOG_DEFAULTS['resolution']:g} m)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="stop after this long (alone: no demonstration limit)")
    p.add_argument("--demos", type=int, default=None, metavar="N",
                   help=f"stop after N demonstrations, or drives on a map (default "
                   f"{DEFAULT_DEMOS}, map {MAP_DEFAULTS['demos']}, without --duration)")
    p.add_argument("--size", type=int, default=None,
                   help=f"grid side in cells (default {OBJECTWORLD_DEFAULTS['size']}, "
                   f"map {MAP_DEFAULTS['size']})")
    p.add_argument("--colors", type=int, default=2)
    p.add_argument("--seed", type=int, default=0, help="world seed (demonstrators: seed+1, +2)")
    p.add_argument("--negative-fraction", type=float, default=0.25,
                   help="share of demonstrations from the inverted demonstrator (the bad "
                   "driver on a map) (default 0.25)")
    p.add_argument("--rate", type=float, default=None,
                   help="demonstrations (drives) per second, both demonstrators together "
                   f"(default {OBJECTWORLD_DEFAULTS['rate']:g}, map {MAP_DEFAULTS['rate']:g})")
    p.add_argument("--expert-rate", type=float, default=None,
                   help="overrides the expert's (good driver's) rate")
    p.add_argument("--inverted-rate", type=float, default=None,
                   help="overrides the inverted demonstrator's (bad driver's) rate")
    p.add_argument("--length", type=int, default=None,
                   help=f"steps per demonstration (default {OBJECTWORLD_DEFAULTS['length']}, "
                   f"map {MAP_DEFAULTS['length']})")
    p.add_argument("--algorithm", choices=list(ALGORITHMS), default="lirl")
    p.add_argument("--estimate-proficiency", action="store_true",
                   help="LIRL learns each demonstrator's proficiency with the reward (the "
                   "option estimate_proficiency=true)")
    p.add_argument("--mislabelled", type=int, default=0, metavar="N",
                   help="add a third demonstrator: N demonstrations of the inverted reward "
                   "labelled +1 (objectworld); with --estimate-proficiency the learner finds "
                   "it out")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="algorithm option, e.g. scheme=single (repeatable)")
    p.add_argument("--refit-every", type=int, default=None, metavar="N",
                   help="refit after N new demonstrations (default "
                   f"{OBJECTWORLD_DEFAULTS['refit_every']}, map {MAP_DEFAULTS['refit_every']}; "
                   "0 = off)")
    p.add_argument("--refit-period", type=float, default=None, metavar="SECONDS",
                   help="refit at least this often while demonstrations arrive (default "
                   f"{OBJECTWORLD_DEFAULTS['refit_period']:g}, map "
                   f"{MAP_DEFAULTS['refit_period']:g}; 0 = off)")
    p.add_argument("--features", choices=["binary", "continuous"], default="binary")
    p.add_argument("--domain-id", type=int, default=_default_domain(),
                   help="ROS domain id (default $ROS_DOMAIN_ID or 0); discovery is localhost only")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (default out/session-<timestamp>)")
    p.add_argument("--verbose", action="store_true", help="show the nodes' INFO logs")
    p.add_argument("--foxglove", type=int, nargs="?", const=FOXGLOVE_PORT, default=None,
                   metavar="PORT", help="serve the live session to the Foxglove app on "
                   f"ws://127.0.0.1:PORT (default {FOXGLOVE_PORT}; 0 = a free port; loopback "
                   "only)")
    p.add_argument("--active", action="store_true",
                   help="the learner requests where the next demonstrations start after each "
                   "refit (demonstration_requests) and the demonstrators follow; recorded, "
                   "drawn on reward.png")
    p.add_argument("--requests-per-refit", type=int, default=4, metavar="K",
                   help="start cells per request with --active (default 4)")
    from lirl_ros.core.online.config import LearnerConfig

    learner = p.add_argument_group("the learner's settings (as the learner node's parameters)")
    add_setting_flags(learner, LearnerConfig, skip=OWN_LEARNER_FLAGS)
    record = p.add_mutually_exclusive_group()
    record.add_argument("--record", type=Path, default=None, metavar="DIR",
                        help="record the session into this bag directory (default: on, into "
                        "OUT/bag; see docs/bags.md)")
    record.add_argument("--no-record", action="store_true", help="do not record the session")
    p.set_defaults(handler=cmd_session)


def _record_dir(args: argparse.Namespace) -> Path | None:
    """Where the session records: --record DIR, else OUT/bag (a new name if that exists)."""
    if args.no_record:
        return None
    if args.record is not None:
        return args.record
    out = Path(args.out) / "bag"
    if out.exists():  # a re-run into the same --out: keep both
        out = out.with_name(time.strftime("bag-%Y%m%d-%H%M%S", time.gmtime()))
    return out


def _config(args: argparse.Namespace) -> Any:
    """The SessionConfig the arguments ask for (args.out set already)."""
    from lirl_ros.core.online.config import LearnerConfig
    from lirl_ros.runs.session import SessionConfig

    if any(" " in pair or "," in pair for pair in args.option):
        raise CommandError("--option expects KEY=VALUE without spaces or commas")
    fit_options(args.option, args.algorithm)  # as the learner parses the joined string
    defaults = MAP_DEFAULTS if args.world == "map" else OBJECTWORLD_DEFAULTS

    def given(name: str) -> Any:
        value = getattr(args, name)
        return defaults[name] if value is None else value

    demos = args.demos if args.demos is not None else (
        None if args.duration is not None else
        ROBOT_LOG_DEFAULTS["demos"] if args.robot_log else defaults["demos"])
    config = SessionConfig(
        demos=demos, duration=args.duration, size=given("size"), colors=args.colors,
        seed=args.seed, negative_fraction=args.negative_fraction, rate=given("rate"),
        expert_rate=args.expert_rate, inverted_rate=args.inverted_rate, length=given("length"),
        algorithm=args.algorithm, options=" ".join(args.option),
        refit_every_n=given("refit_every"), refit_period=given("refit_period"),
        feature_kind=args.features, domain_id=args.domain_id, quiet_nodes=not args.verbose,
        record=_record_dir(args), world=args.world, map_kind=args.map_kind,
        estimate_proficiency=args.estimate_proficiency, mislabelled=args.mislabelled,
        foxglove_port=args.foxglove, active=args.active, robot_log=args.robot_log,
        **({"resolution": ROBOT_LOG_DEFAULTS["resolution"]} if args.robot_log else {}),
        requests_per_refit=args.requests_per_refit,
        learner={name: getattr(args, name) for name, _ in flat_settings(LearnerConfig)
                 if name not in OWN_LEARNER_FLAGS and hasattr(args, name)},
    )
    if args.requests_per_refit < 1:
        raise CommandError("--requests-per-refit must be at least 1")
    if args.mislabelled < 0 or (args.mislabelled and args.world == "map"):
        raise CommandError("--mislabelled takes a count >= 0, in the objectworld session")
    if args.estimate_proficiency and "estimate_proficiency" not in _options_of(args.algorithm):
        raise CommandError(f"--estimate-proficiency is an option {args.algorithm} does not "
                           "take (--algorithm lirl does)")
    try:
        config.validate()
    except ValueError as error:
        raise CommandError(str(error)) from error
    return config



def _options_of(algorithm: str) -> set[str]:
    """The option names an algorithm takes (empty for an unknown one: the config says why)."""
    from lirl_ros.core.algorithms.options import option_specs
    from lirl_ros.core.algorithms.registry import get_algorithm

    try:
        return set(option_specs(get_algorithm(algorithm)))
    except ValueError:
        return set()

def status_line(status: Any, phase: str, elapsed: float) -> str:
    """One line: demonstrations by proficiency, refits, last EVD, fit time, phase."""
    if status is None:
        return f"[{elapsed:6.1f} s] waiting for the learner | {phase}"
    # Highest proficiency first, whatever order the groups first arrived in.
    pairs = sorted(
        zip(status.proficiencies, status.demonstrations_per_proficiency), key=lambda pn: -pn[0]
    )
    groups = " ".join(f"{p:+g}:{n}" for p, n in pairs)
    evd = status.evd if status.has_evd else float("nan")
    rejected = f" | rejected {status.rejected_total}" if status.rejected_total else ""
    return (
        f"[{elapsed:6.1f} s] demos {status.demonstrations_total} ({groups or 'none'}) | "
        f"refits {status.refits} | EVD {format_number(evd, '.3g')} | "
        f"fit {format_number(status.fit_seconds, '.2f')} s"
        f"{rejected} | {phase}"
    )


def _terminal_columns(stream: Any) -> int:
    """Columns of the terminal `stream` writes to; 0 when it is not a terminal."""
    try:
        if not stream.isatty():
            return 0
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0


class Progress:
    """A tqdm line on a terminal; elsewhere a plain line every `every` seconds or on change."""

    def __init__(self, total: int | None, stream: Any = None, every: float = 5.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.started = time.monotonic()
        self.every = every
        self._last_print = -math.inf
        self._last_phase = ""
        self._last_refits: int | None = None
        self.bar = None
        if _terminal_columns(self.stream) > 0:  # a zero-width pseudo-terminal shows no bar
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="demo", file=self.stream, dynamic_ncols=True,
                            bar_format="{percentage:3.0f}%|{bar:16}| {n_fmt}/{total_fmt} "
                            "[{elapsed}] {desc}" if total else "[{elapsed}] {desc}")

    def __call__(self, session: Any, status: Any, phase: str) -> None:
        elapsed = time.monotonic() - self.started
        if self.bar is not None:
            if status is not None:
                self.bar.n = int(status.demonstrations_total)
            line = status_line(status, phase, elapsed)
            self.bar.set_description_str(line.split("] ", 1)[1], refresh=True)
            return
        refits = None if status is None else int(status.refits)
        if (phase != self._last_phase or refits != self._last_refits
                or elapsed - self._last_print >= self.every):
            print(status_line(status, phase, elapsed), file=self.stream, flush=True)
            self._last_print = elapsed
        self._last_phase, self._last_refits = phase, refits

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _interrupt() -> None:
    raise KeyboardInterrupt


def check_foxglove(port: int | None) -> None:
    """CommandError unless foxglove-sdk is importable (only asked with --foxglove): a session
    without a Foxglove view never needs it."""
    if port is None:
        return
    try:
        import foxglove  # noqa: F401
    except ImportError as error:
        raise CommandError(
            "--foxglove needs foxglove-sdk: pip install foxglove-sdk (the pinned version: pip "
            "install -r requirements.lock, or bash scripts/bootstrap.sh)"
        ) from error


def cmd_session(args: argparse.Namespace) -> int:
    out = args.out = args.out or Path("out") / f"session-{datetime.now():%Y%m%d-%H%M%S}"
    config = _config(args)
    check_foxglove(config.foxglove_port)
    check_output_dir(out)  # before the session, not after it
    if config.record is not None:
        check_output_dir(config.record, "--record")
    from rclpy.exceptions import ParameterException

    from lirl_ros.nodes.runner import on_stop_signals
    from lirl_ros.runs.session import Session, write_outputs

    try:
        session = Session(config)
    except (ValueError, RuntimeError, ParameterException) as error:
        # bad options, rclpy init failures, values a node's parameter descriptors refuse
        raise CommandError(str(error)) from error
    if config.record is not None:
        print(f"recording to {config.record} (replay: lirl replay {config.record} [--offline])",
              file=sys.stderr)
    if session.foxglove is not None:
        print(f"Foxglove: open {session.foxglove.url} in the Foxglove app (Open connection -> "
              "Foxglove WebSocket)", file=sys.stderr, flush=True)
    progress = Progress(config.demos)
    # SIGINT and SIGTERM end the session cleanly: figures of what was learned, exit 130.
    try:
        with on_stop_signals(_interrupt):
            result = session.run(progress)
    finally:
        progress.close()
    try:
        written = write_outputs(result, out)
    except OSError as error:
        raise write_error(out, error) from error
    final = result.final
    groups = ", ".join(f"{n} at {p:+g}" for p, n in sorted(result.by_proficiency.items(),
                                                           reverse=True))
    print(
        f"session: {result.n_demonstrations} demonstrations ({groups or 'none'}), "
        f"{sum(r.ok for r in result.reports)} refits in {result.seconds:.1f} s"
        + ("" if final is None else
           f"; final EVD {final.evd:.4g} from {final.n_demonstrations} demonstrations "
           f"(zero reward: {result.zero_reward_evd:.4g})")
        + (" [interrupted]" if result.interrupted else "")
    )
    for name, estimate in result.extra.get("proficiency_estimates", {}).items():
        given = estimate.get("given")
        std = estimate.get("std")
        print(f"  proficiency of {name}: estimated {estimate['estimated']:+.2f}"
              + ("" if std is None else f" +- {std:.2f}")
              + (" (unlabelled)" if given is None else f" (labelled {given:+g})"))
    for path in written.values():
        print(f"wrote {path}")
    if result.interrupted:
        return 130
    if result.reports and not any(r.ok for r in result.reports):
        print(f"lirl: error: every refit failed ({len(result.reports)}): "
              f"{result.reports[-1].message}", file=sys.stderr)
        return 1
    return 0
