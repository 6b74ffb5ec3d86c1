"""Offline replay: a recorded bag's demonstrations straight into OnlineLearner, no DDS.

Messages are taken in recorded order and handled as the learner node handles them: the same
conversions (lirl_ros.nodes.convert, which read attributes and so accept rosbags-decoded
messages), the same world ids, the same validation in the core (a demonstration for another
world, with bad indices or a bad proficiency is rejected and counted, never fatal). What
differs is only *when* refits happen: here after every ``refit_every`` accepted demonstrations
and at the end, never on a clock, so the same bag and options give the same reward bit for bit.

Topics are recognised by message type, not by name, so bags written by other tools replay too:
ObjectWorld messages set the world, RewardGrid messages whose source is "true" (or on
/objectworld/true_reward) give the true reward for EVD, Demonstration messages are learned
from. Demonstrations that arrive before any world are held back and fed in order once the
first world arrives (a live learner with a latched world never sees that case).
"""

from __future__ import annotations

import csv
import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lirl_ros.bags import DEMONSTRATION, OBJECT_WORLD, REWARD_GRID, BagError
from lirl_ros.bags.playback import open_for_replay
from lirl_ros.core import evd, get_algorithm
from lirl_ros.core.online import OnlineLearner, RefitReport

__all__ = [
    "EvdRow",
    "OfflineOptions",
    "OfflineReplayError",
    "OfflineResult",
    "replay_offline",
    "write_csv",
    "write_plot",
]

TRUE_REWARD_TOPIC = "/objectworld/true_reward"
CSV_COLUMNS = [
    "world_id", "demonstrations", "evd", "evd_soft", "ok", "fit_seconds", "iterations",
    "objective", "converged", "message",
]


class OfflineReplayError(Exception):
    """The bag cannot be replayed offline at all (no world, no demonstrations, bad options)."""


@dataclass(frozen=True)
class OfflineOptions:
    """What the learner is run with; the defaults are the learner node's."""

    algorithm: str = "lirl"
    options: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    warm_start: bool = True
    refit_every: int = 16  # accepted demonstrations between refits; 0 = only at the end
    final_refit: bool = True  # False with refit_every 0: only count (ingestion benchmarks)
    topics: Sequence[str] | None = None  # restrict to these topics (default: all)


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

    @classmethod
    def from_report(cls, world_id: str, report: RefitReport) -> EvdRow:
        return cls(world_id, report.n_demonstrations, report.evd, report.evd_soft, report.ok,
                   report.seconds, report.iterations, report.objective, report.converged,
                   report.message)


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
    ignored_topics: dict[str, str] = field(default_factory=dict)  # topic -> message type
    worlds: list[str] = field(default_factory=list)
    bad_worlds: list[str] = field(default_factory=list)
    note: str = ""
    zero_reward_evd: float = float("nan")  # the EVD of learning nothing, for scale
    learner: OnlineLearner | None = None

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
        lines += [f"  unusable world: {why}" for why in self.bad_worlds]
        good = [r for r in self.rows if r.ok]
        if good:
            last = good[-1]
            lines.append(f"  {len(good)} refits; final EVD {_fmt(last.evd)} "
                         f"(soft {_fmt(last.evd_soft)}) from {last.demonstrations} demonstrations")
        failed = [r for r in self.rows if not r.ok]
        if failed:
            lines.append(f"  {len(failed)} refits failed; last: {failed[-1].message}")
        return "\n".join(lines)


def _fmt(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.4g}"


def _is_truth(topic: str, msg: Any) -> bool:
    return topic == TRUE_REWARD_TOPIC or str(getattr(msg, "source", "")) == "true"


class _Replay:
    """The message loop; mirrors lirl_ros.nodes.learner.Learner's callbacks."""

    def __init__(self, options: OfflineOptions, result: OfflineResult,
                 on_refit: Callable[[EvdRow], None] | None) -> None:
        from lirl_ros.nodes import convert  # rclpy message types load only here

        self.convert = convert
        self.options = options
        self.result = result
        self.on_refit = on_refit
        self.learner = OnlineLearner(algorithm=options.algorithm, seed=options.seed,
                                     options=dict(options.options),
                                     warm_start=options.warm_start)
        result.learner = self.learner
        self.pending_truth: tuple[str, np.ndarray] | None = None
        self.early: list[Any] = []  # demonstrations before the first world

    # -------------------------------------------------------------------- messages
    def world(self, msg: Any) -> None:
        try:
            world, feature_kind, world_id = self.convert.world_from_msg(msg)
        except (ValueError, TypeError) as error:
            self.result.bad_worlds.append(f"{getattr(msg, 'world_id', '?')!r}: {error}")
            return
        if world_id != self.learner.world_id and self.learner.world is not None:
            self.finish_world()
        self.learner.feature_kind = feature_kind
        if not self.learner.set_world(world, world_id):
            return
        self.result.worlds.append(world_id)
        if self.pending_truth is not None and self.pending_truth[0] == world_id:
            self.truth(*self.pending_truth)
        early, self.early = self.early, []
        for demo in early:
            self.demonstration(demo)

    def true_reward(self, msg: Any) -> None:
        try:
            reward = self.convert.reward_from_msg(msg)
        except (ValueError, TypeError):
            return
        world_id = str(msg.world_id)
        if world_id == self.learner.world_id and self.learner.world is not None:
            self.truth(world_id, reward)
        else:
            self.pending_truth = (world_id, reward)

    def truth(self, world_id: str, reward: np.ndarray) -> None:
        if self.learner.set_true_reward(reward, world_id) is None:
            self.pending_truth = None

    def demonstration(self, msg: Any) -> None:
        if self.learner.world is None:
            self.early.append(msg)
            return
        try:
            states, actions, proficiency, world_id = self.convert.demonstration_from_msg(msg)
            rejection = self.learner.add(states, actions, proficiency, world_id)
        except Exception as error:  # noqa: BLE001 - as the learner node: input never crashes
            self.learner.rejected[f"unusable message ({type(error).__name__})"] += 1
            self.learner.last_rejection = f"{type(error).__name__}: {error}"
            return
        every = self.options.refit_every
        if rejection is None and 0 < every <= self.learner.accepted_since_fit:
            self.refit()

    # ---------------------------------------------------------------------- refits
    def refit(self) -> None:
        try:
            report = self.learner.refit()
        except Exception as error:  # noqa: BLE001 - a bad option is reported, not a crash
            report = RefitReport(False, f"fit raised {type(error).__name__}: {error}",
                                 self.learner.n_demonstrations, 0.0)
        row = EvdRow.from_report(self.learner.world_id, report)
        self.result.rows.append(row)
        if self.on_refit is not None:
            self.on_refit(row)

    def finish_world(self) -> None:
        """The final refit of a world: on everything not yet fitted."""
        learner = self.learner
        if learner.world is None or learner.n_demonstrations == 0:
            return
        if self.options.final_refit and (learner.accepted_since_fit > 0 or not any(
            r.world_id == learner.world_id for r in self.result.rows
        )):
            self.refit()
        self.collect()

    def collect(self) -> None:
        learner, result = self.learner, self.result
        result.world_id = learner.world_id
        result.reward = None if learner.reward is None else learner.reward.copy()
        proficiencies, counts = learner.demonstrations_by_proficiency()
        result.by_proficiency = {float(p): int(n) for p, n in zip(proficiencies, counts)}
        if learner.world is not None and learner.true_reward is not None:
            result.zero_reward_evd = float(evd(learner.world.mdp, learner.true_reward,
                                               np.zeros(learner.world.n_states)))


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
    if options.refit_every < 0:
        raise OfflineReplayError(f"refit_every must be >= 0, got {options.refit_every}")
    try:
        get_algorithm(options.algorithm)
    except ValueError as error:
        raise OfflineReplayError(str(error)) from error
    result = OfflineResult(Path(bag))
    with open_for_replay(bag) as opened:
        result.note = opened.note
        reader = opened.reader
        topics = reader.topics()
        if options.topics is not None:
            missing = sorted(set(options.topics) - set(topics))
            if missing:
                raise BagError(opened.path, f"topics not in the bag: {', '.join(missing)}")
            topics = {t: s for t, s in topics.items() if t in set(options.topics)}
        used = {DEMONSTRATION, OBJECT_WORLD, REWARD_GRID}
        result.ignored_topics = {t: s.msgtype for t, s in topics.items() if s.msgtype not in used}
        wanted = [t for t, s in topics.items() if s.msgtype in used]
        worlds = [t for t in wanted if topics[t].msgtype == OBJECT_WORLD]
        demos = [t for t in wanted if topics[t].msgtype == DEMONSTRATION]
        have = ", ".join(f"{t} ({s.msgtype})" for t, s in topics.items()) or "no topics"
        if not any(topics[t].count for t in worlds):
            raise OfflineReplayError(
                f"{opened.path}: no {OBJECT_WORLD} message; offline replay takes the world from "
                f"the bag (it has {have})"
            )
        if not any(topics[t].count for t in demos):
            raise OfflineReplayError(
                f"{opened.path}: no {DEMONSTRATION} message to learn from (it has {have})"
            )
        for t in wanted:
            if topics[t].problem:
                result.unreadable[t] = topics[t].count

        replay = _Replay(options, result, on_refit)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=sum(topics[t].count for t in demos), unit="demo", desc="replay",
                       leave=False, disable=None)  # None: off when stderr is no terminal
            replay.on_refit = _with_bar(bar, on_refit)
        try:
            for message in reader.messages(wanted):
                if message.msgtype == DEMONSTRATION:
                    result.demonstrations_seen += 1
                    if bar is not None:
                        bar.update(1)
                    replay.demonstration(message.msg)
                elif message.msgtype == OBJECT_WORLD:
                    replay.world(message.msg)
                elif _is_truth(message.topic, message.msg):
                    replay.true_reward(message.msg)
        finally:
            if bar is not None:
                bar.close()
        for topic, n in reader.skipped.items():
            result.unreadable[topic] = max(result.unreadable.get(topic, 0), n)
    learner = replay.learner
    if learner.world is None:
        reasons = "; ".join(result.bad_worlds) or "none could be used"
        raise OfflineReplayError(f"{result.bag}: no usable {OBJECT_WORLD} message ({reasons})")
    replay.finish_world()
    result.rejected = Counter(learner.rejected)
    result.last_rejection = learner.last_rejection
    result.accepted = sum(result.by_proficiency.values())
    return result


def _with_bar(bar: Any, then: Callable[[EvdRow], None] | None) -> Callable[[EvdRow], None]:
    def on_refit(row: EvdRow) -> None:
        bar.set_postfix_str(f"EVD {_fmt(row.evd)} at {row.demonstrations}", refresh=False)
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
                             int(r.converged), r.message])
    return path


def write_plot(rows: Sequence[EvdRow], path: Path, label: str, title: str,
               zero_reward_evd: float | None = None) -> Path:
    """The EVD curve of the last world (lirl_ros.plots)."""
    from lirl_ros import plots

    world = rows[-1].world_id if rows else ""
    good = [r for r in rows if r.ok and r.world_id == world]
    xs, ys = [r.demonstrations for r in good], [r.evd for r in good]
    figure = plots.plot_evd_curve(xs, ys, zero_reward_evd, label=label, title=title)
    return plots.save(figure, path)
