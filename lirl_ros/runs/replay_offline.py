"""Offline replay: a recorded bag's demonstrations straight into OnlineLearner, no DDS.

Messages are taken in recorded order and handed to ``OnlineLearner.receive``, as the learner
node's callbacks hand them, and a refit runs whenever the learner's refit policy wants one
(``refit_wanted``), as the node's worker asks it: so every input rule (conversions, world ids and
switches, pending truth, demonstrations held before the first world, validation and rejection
counts) and every refit rule is the live learner's, from the same LearnerConfig. What differs is
the clock: refits come by count (refit_every_n, early_refits) and at the end of each world, and
refit_period, 0 here unless given, is measured on the bag's recorded time; so the same bag and
options give the same reward bit for bit.

Topics are recognised by message type, not by name, so bags written by other tools replay too:
ObjectWorld messages set the world, RewardGrid messages whose source is "true" (or on the true
reward topic) give the true reward for EVD, Demonstration messages are learned from. With
``world="map"`` the world is the map (``map_topic``, nav_msgs/OccupancyGrid) with the layers on
``feature_topics``, and drives come from nav_msgs/Path topics with a proficiency each
(``path_topics``) and from every PathDemonstration topic, or from a robot's own log: pose
streams with a proficiency each (``pose_topics``) through every tf2_msgs/TFMessage topic, goals
on ``goal_topic``, drives under way handed over at the end of the bag. A map world's learned
reward is also written as a cost map in the map's own geometry (``costmap.yaml`` + ``.pgm``).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.bags import (
    DEMONSTRATION,
    NAV_PATH,
    OBJECT_WORLD,
    OCCUPANCY_GRID,
    PATH_DEMONSTRATION,
    REWARD_GRID,
    BagError,
)
from lirl_ros.bags.playback import open_for_replay
from lirl_ros.core.algorithms.results import free_reward
from lirl_ros.core.algorithms.transfer import reward_on_map
from lirl_ros.core.engine.evd import evd
from lirl_ros.core.engine.goals import demonstrator_options
from lirl_ros.core.io.poses import POSE, POSE_TYPES
from lirl_ros.core.online.config import LearnerConfig, learner_config
from lirl_ros.core.online.learner import OnlineLearner, RefitReport
from lirl_ros.core.online.storage import save_fit
from lirl_ros.core.worlds.mapio import cost_from_reward, export_costmap
from lirl_ros.core.worlds.validation import judge_held_out
from lirl_ros.core.worlds.world import start_distribution
from lirl_ros.nodes.replay_options import OFFLINE_DEFAULTS
from lirl_ros.nodes.topics import MAP_TRUE_REWARD_TOPIC, TRUE_REWARD_TOPIC
from lirl_ros.runs.outputs import format_number, write_json

__all__ = [
    "OFFLINE_DEFAULTS",
    "EvdRow",
    "KeptWorld",
    "OfflineOptions",
    "OfflineReplayError",
    "OfflineResult",
    "offline_config",
    "replay_offline",
    "write_csv",
    "write_outputs",
    "write_plot",
]

#: Topics whose RewardGrids are the truth (as bags name them in the root namespace), besides
#: any RewardGrid whose source is "true".
TRUE_REWARD_TOPICS = (TRUE_REWARD_TOPIC, MAP_TRUE_REWARD_TOPIC)
CSV_COLUMNS = [
    "world_id", "demonstrations", "evd", "evd_soft", "ok", "fit_seconds", "iterations",
    "objective", "converged", "message", "start", "held_out_nll",
]


class OfflineReplayError(Exception):
    """The bag cannot be replayed offline at all (no world, no demonstrations, bad options)."""


def offline_config(**flat: Any) -> LearnerConfig:
    """A LearnerConfig from flat names over offline replay's defaults (OFFLINE_DEFAULTS)."""
    return learner_config(**{**OFFLINE_DEFAULTS, **flat})


@dataclass(frozen=True)
class OfflineOptions:
    """What the replay runs: the learner's settings, and which of the bag's topics feed it."""

    learner: LearnerConfig = field(default_factory=offline_config)
    final_refit: bool = True  # False with refit_every_n 0: only count (ingestion benchmarks)
    topics: Sequence[str] | None = None  # restrict to these topics (default: all)
    map_topic: str = "/map"  # with world_source map; the layers are the learner's feature_topics
    path_topics: dict[str, float] = field(default_factory=dict)  # Path topic -> proficiency
    pose_topics: dict[str, float] = field(default_factory=dict)  # pose topic -> proficiency
    goal_topic: str = ""  # PoseStamped goals that end drives, where the bag has the topic
    #: Keep each world's demonstrations (KeptWorld) for a joint fit over at most this many
    #: worlds, a world more an OfflineReplayError (0: keep none; runs.replay_joint)
    keep_worlds: int = 0


@dataclass(frozen=True)
class KeptWorld:
    """One world of a replay and what was learned from in it, for a joint fit."""

    world: Any  # a World
    counts: Any  # its accepted demonstrations (DemonstrationCounts)
    true_reward: np.ndarray | None
    held_out: tuple[Any, ...]


@dataclass(frozen=True)
class EvdRow:
    """One refit: how many demonstrations it learned from and how good the reward was."""

    world_id: str
    demonstrations: int
    evd: float
    evd_soft: float
    ok: bool
    fit_seconds: float
    iterations: int
    objective: float
    converged: bool
    message: str
    start: str = ""  # the published fit's start: warm, cold ("" for a failed refit)
    held_out_nll: float = float("nan")  # per step, where select=held_out judged the fits

    @classmethod
    def from_report(cls, world_id: str, report: RefitReport) -> EvdRow:
        return cls(world_id, report.n_demonstrations, report.evd, report.evd_soft, report.ok,
                   report.seconds, report.iterations, report.objective, report.converged,
                   report.message, report.start, report.held_out_nll)


@dataclass
class OfflineResult:
    """Everything a replay learned and every message it could not use, with reasons."""

    bag: Path
    rows: list[EvdRow] = field(default_factory=list)
    reward: np.ndarray | None = None  # the last good reward of the last world
    world_id: str = ""
    demonstrations_seen: int = 0
    accepted: int = 0
    by_proficiency: dict[float, int] = field(default_factory=dict)
    rejected: Counter[str] = field(default_factory=Counter)  # reason class -> count
    last_rejection: str = ""
    unreadable: dict[str, int] = field(default_factory=dict)  # topic -> undecodable messages
    outdated: dict[str, int] = field(default_factory=dict)  # topic -> messages today's type
    # cannot decode (an older bag's): read here with the bag's definition, lost to a live learner
    outdated_why: dict[str, str] = field(default_factory=dict)  # topic -> the first one's why
    ignored_topics: dict[str, str] = field(default_factory=dict)  # topic -> message type
    worlds: list[str] = field(default_factory=list)
    bad_worlds: list[str] = field(default_factory=list)
    note: str = ""
    zero_reward_evd: float = float("nan")  # the EVD of learning nothing, for scale
    learner: OnlineLearner | None = None
    world: Any = None  # the last world (a World)
    variance: np.ndarray | None = None
    true_reward: np.ndarray | None = None
    path_cuts: dict[str, int] = field(default_factory=dict)  # why parts of drives were cut
    proficiency_estimates: dict[str, Any] = field(default_factory=dict)  # estimate_proficiency
    robot_log: dict[str, int] = field(default_factory=dict)  # a robot log's cuts and refusals
    held_out: tuple[Any, ...] = ()  # held-out drive pieces (core.worlds.validation)
    holdout: Any = None  # their HoldoutReport on the final reward, with holdout > 0
    fit: Any = None  # the last fit (FitResult): model.npz, for lirl apply and --init
    predict_map_cells: bool = True  # the learner's map setting: the cost map per map cell
    kept: list[KeptWorld] = field(default_factory=list)  # with keep_worlds: each world's

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    def summary(self) -> str:
        groups = ", ".join(f"{n} at {p:+g}" for p, n in sorted(self.by_proficiency.items(),
                                                               reverse=True))
        lines = [f"{self.bag}: {self.demonstrations_seen} demonstrations, {self.accepted} "
                 f"accepted ({groups or 'none'}), {self.rejected_total} rejected"]
        lines += [f"  rejected ({reason}): {n}" for reason, n in sorted(self.rejected.items())]
        if self.rejected_total:
            lines.append(f"  last rejection: {self.last_rejection}")
        lines += [f"  unreadable messages on {t}: {n}" for t, n in sorted(self.unreadable.items())]
        lines += [f"  messages today's type does not decode on {t}: {n} (recorded before the "
                  f"type changed: {self.outdated_why[t]}; read with the bag's definition here, "
                  "a live learner would not get them)" for t, n in sorted(self.outdated.items())]
        lines += [f"  unusable world: {why}" for why in self.bad_worlds]
        if self.robot_log:
            log = ", ".join(f"{n} {reason}" for reason, n in sorted(self.robot_log.items()))
            lines.append(f"  robot log (pose streams into drives): {log}")
        if self.path_cuts:
            cuts = ", ".join(f"{n} {reason}" for reason, n in sorted(self.path_cuts.items()))
            lines.append(f"  drives cut: {cuts}")
        good = [r for r in self.rows if r.ok]
        if good:
            last = good[-1]
            lines.append(f"  {len(good)} refits; final EVD {format_number(last.evd)} "
                         f"(soft {format_number(last.evd_soft)}) from {last.demonstrations} demonstrations")
        failed = [r for r in self.rows if not r.ok]
        if failed:
            lines.append(f"  {len(failed)} refits failed; last: {failed[-1].message}")
        if self.holdout is not None:
            lines.append(f"  {self.holdout.summary()}")
        elif self.held_out:
            lines.append(f"  {len(self.held_out)} drive pieces held out, not judged (no reward)")
        return "\n".join(lines)


def _is_truth(topic: str, msg: Any) -> bool:
    return (topic in TRUE_REWARD_TOPICS or topic.lstrip("/") in TRUE_REWARD_TOPICS
            or str(getattr(msg, "source", "")) == "true")


class ReplayLoop:
    """The message loop replay_offline runs over a bag: one OnlineLearner fed message by
    message, refitted whenever its refit policy wants. Any World can be set on
    ``loop.learner`` directly (set_world)."""

    def __init__(self, options: OfflineOptions, result: OfflineResult,
                 on_refit: Callable[[EvdRow], None] | None) -> None:
        self.options = options
        self.result = result
        self.on_refit = on_refit
        self.learner = OnlineLearner(options.learner,
                                     on_world_change=lambda _: self.finish_world())
        result.learner = self.learner
        self._last_refit_ns: int | None = None  # the bag's clock at the last refit

    def receive(self, kind: str, msg: Any, timestamp_ns: int = 0, *, source: str = "",
                proficiency: float = math.nan, msgtype: str = "") -> None:
        """One recorded message (OnlineLearner.receive's kinds), then a refit if one is
        wanted, idle time measured on the recording's clock."""
        arrival = self.learner.receive(kind, msg, source=source, proficiency=proficiency,
                                       msgtype=msgtype)
        if arrival.new and arrival.world is not None:
            self.result.worlds.append(arrival.world.world_id)
            if 0 < self.options.keep_worlds < len(self.result.worlds):
                raise OfflineReplayError(f"{self.result.bag}: more than "
                                         f"{self.options.keep_worlds} worlds for a joint fit")
        self._refit_if_wanted(timestamp_ns)

    def finish_drives(self, timestamp_ns: int) -> None:
        """The end of the bag: drives under way are learned (as the live learner does at
        shutdown), then a refit if one is wanted."""
        self.learner.finish_drives()
        self._refit_if_wanted(timestamp_ns)

    def _refit_if_wanted(self, timestamp_ns: int) -> None:
        if self._last_refit_ns is None:
            self._last_refit_ns = timestamp_ns
        idle = (timestamp_ns - self._last_refit_ns) / 1e9
        if self.learner.refit_wanted(idle_seconds=idle):
            self.refit()
            self._last_refit_ns = timestamp_ns

    # ---------------------------------------------------------------------- refits
    def refit(self) -> None:
        try:
            refit = self.learner.refit()
            world_id, report = refit.world_id, refit.report
        except Exception as error:  # noqa: BLE001 - a bad option is reported, not a crash
            state = self.learner.state()
            world_id, report = state.world_id, RefitReport(
                False, f"fit raised {type(error).__name__}: {error}", state.n_demonstrations, 0.0)
        row = EvdRow.from_report(world_id, report)
        self.result.rows.append(row)
        if self.on_refit is not None:
            self.on_refit(row)

    def finish_world(self) -> None:
        """The final refit of a world, on everything not yet fitted (as a refit the live
        learner is asked for at the end), then what it learned."""
        state = self.learner.state()
        if state.world is None or state.n_demonstrations == 0:
            return
        if self.options.final_refit and self.learner.refit_wanted(requested=True):
            self.refit()
        self.collect()

    def collect(self) -> None:
        state, result = self.learner.state(), self.result
        result.world_id = state.world_id
        result.reward = None if state.reward is None else state.reward.copy()
        result.by_proficiency = {float(p): int(n) for p, n in zip(state.proficiencies,
                                                                  state.counts)}
        result.world = world = state.world
        result.variance = None if state.variance is None else state.variance.copy()
        result.true_reward = truth = state.true_reward
        result.path_cuts = dict(state.path_cuts)
        result.robot_log = dict(state.robot_log)
        result.proficiency_estimates = state.proficiency_estimates()
        result.held_out = state.held_out
        result.fit = state.last_fit
        result.predict_map_cells = self.learner.config.map.predict_map_cells
        if self.options.keep_worlds:
            result.kept.append(KeptWorld(world, self.learner.demonstrations(), truth,
                                         state.held_out))
        if state.held_out and result.reward is not None and world is not None:
            result.holdout = judge_held_out(
                world, result.reward, list(state.held_out), truth=truth,
                demonstrator=demonstrator_options(self.learner.config.fit_options),
                free_reward=free_reward(result.fit))
        if world is not None and truth is not None:
            result.zero_reward_evd = float(evd(world.mdp, truth, np.zeros(world.n_states),
                                               start=start_distribution(world)))


def replay_offline(
    bag: Path | str,
    options: OfflineOptions | None = None,
    *,
    on_refit: Callable[[EvdRow], None] | None = None,
    progress: bool = False,
) -> OfflineResult:
    """Replay a bag into a fresh OnlineLearner; see the module doc for what is used how.

    Raises BagError for bags that cannot be read at all and OfflineReplayError when the bag
    holds nothing to learn from (no world, no demonstrations) or the algorithm is unknown.
    """
    options = options or OfflineOptions()
    result = OfflineResult(Path(bag))
    replay = ReplayLoop(options, result, on_refit)
    with open_for_replay(bag) as opened:
        result.note = opened.note
        reader = opened.reader
        topics = reader.topics()
        if options.topics is not None:
            missing = sorted(set(options.topics) - set(topics))
            if missing:
                raise BagError(opened.path, f"topics not in the bag: {', '.join(missing)}")
            topics = {t: s for t, s in topics.items() if t in set(options.topics)}
        routes = _routes(opened.path, topics, options)
        result.ignored_topics = {t: s.msgtype for t, s in topics.items() if t not in routes}
        wanted = list(routes)
        learned = [t for t in wanted if routes[t] in LEARNED]
        for t in wanted:
            if topics[t].problem:
                result.unreadable[t] = topics[t].count

        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=sum(topics[t].count for t in learned), unit="demo", desc="replay",
                       leave=False, disable=None)  # None: off when stderr is no terminal
            replay.on_refit = _with_bar(bar, on_refit)
        proficiencies = {**options.path_topics, **options.pose_topics}
        today = opened.today_types("read here with the bag's own definition; a live learner "
                                   "would not get it")
        last_ns = 0
        try:
            for message in reader.messages(wanted):
                kind, topic = routes[message.topic], message.topic
                last_ns = message.timestamp_ns
                if kind in LEARNED:
                    result.demonstrations_seen += 1
                    if bar is not None:
                        bar.update(1)
                if kind == "true_reward" and not _is_truth(topic, message.msg):
                    continue
                today.today_bytes(message)  # warned about and counted where it does not decode
                replay.receive(kind, message.msg, message.timestamp_ns, source=topic,
                               proficiency=proficiencies.get(topic, math.nan),
                               msgtype=topics[topic].msgtype)
            replay.finish_drives(last_ns)
        finally:
            if bar is not None:
                bar.close()
        for topic, n in reader.skipped.items():
            result.unreadable[topic] = max(result.unreadable.get(topic, 0), n)
        result.outdated, result.outdated_why = dict(today.undecodable), dict(today.reasons)
    state = replay.learner.state()
    result.bad_worlds = list(state.unusable_worlds)
    if state.world is None:
        reasons = "; ".join(result.bad_worlds) or "none could be used"
        what = (f"map on {options.map_topic} with its layers" if options.learner.is_map
                else f"{OBJECT_WORLD} message")
        raise OfflineReplayError(f"{result.bag}: no usable {what} ({reasons})")
    replay.finish_world()
    state = replay.learner.state()
    result.rejected = Counter(state.rejected)
    result.last_rejection = state.last_rejection
    result.accepted = sum(result.by_proficiency.values())
    return result


#: The type of /tf and /tf_static.
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
#: Inputs that are demonstrations (counted, on the progress bar).
LEARNED = ("demonstration", "path", "path_demonstration")


def _routes(bag: Path, topics: dict[str, Any], options: OfflineOptions) -> dict[str, str]:
    """What each topic of the bag is (the OnlineLearner.receive kind it is fed as); errors
    name what is missing."""
    have = ", ".join(f"{t} ({s.msgtype})" for t, s in topics.items()) or "no topics"
    is_map = options.learner.is_map
    routes: dict[str, str] = {}
    for topic, summary in topics.items():
        kind = {DEMONSTRATION: "demonstration", REWARD_GRID: "true_reward",
                PATH_DEMONSTRATION: "path_demonstration"}.get(summary.msgtype)
        if not is_map and summary.msgtype == OBJECT_WORLD:
            kind = "world"
        if kind is not None:
            routes[topic] = kind
    if is_map:
        named = {options.map_topic: ("map", (OCCUPANCY_GRID,))}
        named.update({t: ("layer", (OCCUPANCY_GRID,)) for t in options.learner.map.feature_topics})
        named.update({t: ("path", (NAV_PATH,)) for t in options.path_topics})
        named.update({t: ("pose", POSE_TYPES) for t in options.pose_topics})
        if options.goal_topic in topics:
            named[options.goal_topic] = ("goal", (POSE,))
        for topic, (kind, msgtypes) in named.items():
            if topic not in topics:
                raise BagError(bag, f"{kind} topic {topic} is not in the bag (it has {have})")
            if topics[topic].msgtype not in msgtypes:
                raise BagError(bag, f"{kind} topic {topic} holds {topics[topic].msgtype}, "
                               f"not {' or '.join(msgtypes)}")
            routes[topic] = kind
        if options.pose_topics:  # every TF topic of the bag (a namespace's /robot1/tf too)
            routes.update({t: "static_transforms" if t.endswith("tf_static") else "transforms"
                           for t, summary in topics.items() if summary.msgtype == TF_MESSAGE})
        if not topics[options.map_topic].count:
            raise OfflineReplayError(f"{bag}: no map message on {options.map_topic}")
    elif not any(topics[t].count for t, k in routes.items() if k == "world"):
        raise OfflineReplayError(
            f"{bag}: no {OBJECT_WORLD} message; offline replay takes the world from the bag "
            f"(it has {have})"
        )
    if not any(topics[t].count for t, k in routes.items() if k in (*LEARNED, "pose")):
        what = ("drive (nav_msgs/msg/Path on a --path-topic, a pose on a --pose-topic, or "
                "PathDemonstration)"
                if is_map else DEMONSTRATION)
        raise OfflineReplayError(f"{bag}: no {what} message to learn from (it has {have})")
    return routes


def _with_bar(bar: Any, then: Callable[[EvdRow], None] | None) -> Callable[[EvdRow], None]:
    def on_refit(row: EvdRow) -> None:
        bar.set_postfix_str(f"EVD {format_number(row.evd)} at {row.demonstrations}", refresh=False)
        if then is not None:
            then(row)

    return on_refit


def write_csv(rows: Sequence[EvdRow], path: Path) -> Path:
    """EVD after each refit against the number of demonstrations, one row per refit."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for r in rows:
            writer.writerow([r.world_id, r.demonstrations, repr(r.evd), repr(r.evd_soft),
                             int(r.ok), f"{r.fit_seconds:.4f}", r.iterations, repr(r.objective),
                             int(r.converged), r.message, r.start, repr(r.held_out_nll)])
    return path


def write_plot(rows: Sequence[EvdRow], path: Path, label: str, title: str,
               zero_reward_evd: float | None = None) -> Path:
    """The EVD curve of the last world (lirl_ros.runs.plots)."""
    from lirl_ros.runs import plots

    world = rows[-1].world_id if rows else ""
    good = [r for r in rows if r.ok and r.world_id == world]
    xs, ys = [r.demonstrations for r in good], [r.evd for r in good]
    figure = plots.plot_evd_curve(xs, ys, zero_reward_evd, label=label, title=title)
    return plots.save(figure, path)


def write_outputs(result: OfflineResult, out: Path, label: str, bag_name: str,
                  plots: bool = True) -> list[Path]:
    """evd.csv, reward.npy (row-major, y * width + x), variance.npy, summary.json, and the
    figures: evd.png and, with a known truth, reward.png (learned beside true)."""
    out.mkdir(parents=True, exist_ok=True)
    written = [write_csv(result.rows, out / "evd.csv")]
    if result.reward is not None:
        written.append(out / "reward.npy")
        np.save(written[-1], result.reward)
    if result.variance is not None:
        written.append(out / "variance.npy")
        np.save(written[-1], result.variance)
    if result.fit is not None and save_fit(result.fit, out / "model.npz", result.world):
        written.append(out / "model.npz")  # with the world's feature names: lirl apply
    good = [r for r in result.rows if r.ok]
    on_map = None
    if result.reward is not None and getattr(result.world, "blocked", None) is not None:
        on_map = reward_on_map(result.world, result.reward, result.fit,
                               predict=result.predict_map_cells)
    written.append(write_json({
        "bag": str(result.bag), "world_id": result.world_id,
        "demonstrations_seen": result.demonstrations_seen, "accepted": result.accepted,
        "by_proficiency": {f"{p:g}": n for p, n in result.by_proficiency.items()},
        "rejected": dict(result.rejected), "drives_cut": result.path_cuts,
        **({"robot_log": result.robot_log} if result.robot_log else {}),
        "proficiency_estimates": result.proficiency_estimates,
        "unreadable": result.unreadable, "outdated": result.outdated, "refits": len(good),
        "final_evd": good[-1].evd if good else None,
        "free_reward": free_reward(result.fit),
        **({"holdout": result.holdout.as_dict()} if result.holdout is not None else {}),
        "zero_reward_evd": result.zero_reward_evd,
        **({"cost_map_cells": on_map.how} if on_map is not None else {}),
        "rows": [asdict(r) for r in result.rows],
    }, out / "summary.json"))
    if on_map is not None:
        written.append(export_costmap(result.reward, result.world, out, "costmap",
                                      on_map.reward if on_map.how == "predicted" else None,
                                      free_reward(result.fit)))
        written.append(written[-1].with_suffix(".pgm"))
    if plots and good:
        written.append(write_plot(
            result.rows, out / "evd.png", label=label,
            title=f"offline replay of {bag_name}: EVD against demonstrations",
            zero_reward_evd=result.zero_reward_evd,
        ))
    if plots and result.holdout is not None and result.world.blocked is not None:
        from lirl_ros.runs import plots as figures

        report = result.holdout
        figure = figures.plot_holdout(
            cost_from_reward(result.reward, result.world.blocked, free_reward(result.fit)),
            result.world, report.judged,
            report.planned, f"{bag_name}: held-out drives and planned routes "
            f"({report.agreement:.0%} within a cell)")
        written.append(figures.save(figure, out / "holdout.png"))
    if plots and result.reward is not None and result.true_reward is not None:
        from lirl_ros.runs import plots as figures

        figure = figures.plot_reward_comparison(
            result.reward, result.true_reward, result.world,
            title=f"offline replay of {bag_name}: EVD {format_number(good[-1].evd if good else None)}",
            learned_title=f"learned reward ({label})")
        written.append(figures.save(figure, out / "reward.png"))
    return written
