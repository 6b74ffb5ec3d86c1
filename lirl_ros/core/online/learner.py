"""The learner's core: streamed inputs in, warm-started refits out. No ROS here.

The learner node, `lirl replay --offline` and the active bench all drive this one class (every
input through ``receive(kind, msg)``, a refit whenever ``refit_wanted()`` says so, ``state()``),
so a session replayed offline with the same LearnerConfig learns what the live learner learned.
Input rules are the InputGate's (core.online.gate), a robot's log becomes drives in the
RobotLogIntake (core.online.robot_log), when and how to refit is the RefitSchedule's
(core.online.refit); here are the world, its problem and the refit (from the last good solution,
keeping the previous reward when one fails or yields a non-finite reward).
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.registry import fit_inputs
from lirl_ros.core.algorithms.results import FitResult
from lirl_ros.core.engine.cancel import FitCancelled, cancellable
from lirl_ros.core.engine.demos import END_GOAL, DemonstrationCounts
from lirl_ros.core.io import messages
from lirl_ros.core.online.config import ALL_WORLDS, LearnerConfig, RefitPolicy
from lirl_ros.core.online.gate import INPUT_KINDS, InputGate, Read
from lirl_ros.core.online.holdout import Holdout
from lirl_ros.core.online.kept import KeptWorlds
from lirl_ros.core.online.refit import RefitJob, RefitSchedule
from lirl_ros.core.online.robot_log import ROBOT_LOG_KINDS, RobotLogIntake
from lirl_ros.core.online.state import Arrival, LearnerState, Refit, RefitReport, Rejection
from lirl_ros.core.online.truth import TrueReward
from lirl_ros.core.worlds.union import WorldUnion
from lirl_ros.core.worlds.world import World, check_world

__all__ = ["INPUT_KINDS", "OnlineLearner", "Refit", "RefitReport"]

class OnlineLearner:
    """Aggregates demonstrations for one world and refits an IRL algorithm on request."""

    def __init__(self, config: LearnerConfig | None = None, *,
                 on_world_change: Callable[[OnlineLearner], None] | None = None) -> None:
        #: Checked once, on construction (an unknown algorithm or option is a ValueError).
        self.config = config if config is not None else LearnerConfig()
        #: Called just before a new world replaces the current one (offline replay's last refit).
        self.on_world_change = on_world_change
        self.options = self.config.fit_options  # parsed and checked against the algorithm
        #: LIRL learns each demonstrator's proficiency: groups by demonstrator id, NaN labels
        self.estimating = fit_inputs(self.config.algorithm, self.options).groups_by_demonstrator
        self._lock = threading.Lock()
        self._gate = InputGate(self.config.limits, self.config.world_policy, self.estimating,
                               self.config.map if self.config.is_map else None)
        self._schedule = RefitSchedule(self.config.refit)
        self._robot = RobotLogIntake(self.config.drives,
                                     self.config.limits.max_demonstration_length)
        self._truth = TrueReward()
        self._holdout = Holdout(self.config.validation.holdout, self.config.seed)
        self._world: World | None = None
        self._world_id = self._frame_id = ""
        self._features: np.ndarray | None = None
        self._counts: DemonstrationCounts | None = None
        self._last_fit: FitResult | None = None
        self._reward: np.ndarray | None = None
        self._variance: np.ndarray | None = None
        self._history: list[RefitReport] = []
        #: With world_policy all, every world seen (up to the union's limits) and its part.
        self._kept = KeptWorlds() if self.config.world_policy == ALL_WORLDS else None
        self._fitted_on: WorldUnion | None = None  # the union the last fit learned on
        self._problem = 0  # counts new worlds and resets: a fit of an older one is dropped
        self._stop_fits = threading.Event()  # set when the problem changes: its fits stop

    # ------------------------------------------------------------------------ inputs
    def receive(self, kind: str, msg: Any, *, source: str = "", proficiency: float = math.nan,
                msgtype: str = "") -> Arrival:
        """One message of a kind in INPUT_KINDS (its topic in `source`, a Path or pose topic's
        proficiency): what it did; bad input is refused, never raised."""
        if kind not in INPUT_KINDS:
            raise ValueError(f"unknown input kind {kind!r}; one of {', '.join(INPUT_KINDS)}")
        if kind in ROBOT_LOG_KINDS:
            with self._lock:
                drives = self._robot.receive(kind, msg, source, proficiency, msgtype)
            return self._drives(drives)
        read = self._gate.read(kind, msg, source, proficiency)
        if read.kind in ("demonstration", "drive"):
            try:
                arrival = self._learn(read)
            except Exception as error:  # noqa: BLE001 - input never takes the learner down
                with self._lock:
                    arrival = Arrival(self._gate.reject(self._gate.unreadable(kind, error)))
        elif read.kind == "world":
            arrival = Arrival(world=read.value, new=self._enter(read.value, read.frame_id))
        elif read.kind == "true_reward":
            arrival = Arrival(problem=self._truth.set(read.value.reward, read.value.world_id)
                              or "")
        else:
            with self._lock:
                arrival = self._gate.no_input(read)
        return self._asked(arrival)

    def _asked(self, arrival: Arrival) -> Arrival:
        """The arrival with the refit policy's answer, asked once for it."""
        with self._lock:
            due = self._counts is not None and self._schedule.ask(self._total())
        return dataclasses.replace(arrival, due=True) if due else arrival

    def _learn(self, read: Read) -> Arrival:
        """A demonstration or a drive: held before any world, else judged and folded in."""
        if read.kind == "drive":
            return self._drive(*read.value)
        got = read.value
        with self._lock:
            if self._world is None:
                return self._gate.hold("demo", got, got.states.size + got.actions.size)
            return Arrival(self._accept(got.states, got.actions, got.proficiency, got.world_id,
                                        key=(got.demonstrator_id, got.sequence)))

    def _drive(self, path: messages.ReceivedPath, proficiency: float, demonstrator_id: str,
               key: tuple[str, int] | None) -> Arrival:
        """A drive cut into demonstrations on the map world (cuts counted by the gate)."""
        with self._lock:
            if self._world is None:
                return self._gate.hold("path", (path, proficiency, demonstrator_id, key),
                                       path.xy.size)
            world = self._world
            refused = self._gate.drive(path, key, world, self._frame_id)
        if refused is not None:
            return Arrival(refused)
        min_steps = self.config.map.min_path_steps
        conversion = self._gate.cut(world, path.xy, min_steps)
        with self._lock:  # the drive counts once, however many of its pieces are refused
            return self._gate.pieces(
                conversion, min_steps, self._world is world,
                lambda s, a: self._accept(s, a, proficiency, None, None, demonstrator_id,
                                          END_GOAL, hold=False),
                lambda pieces: self._holdout.takes(world, pieces, proficiency))

    def _drives(self, drives: list[tuple[messages.ReceivedPath, float, str]]) -> Arrival:
        """Finished drives of a robot's log, learned as paths; the last refusal, if any."""
        arrivals = [self._drive(path, p, topic, None) for path, p, topic in drives]
        refused = next((a.rejection for a in reversed(arrivals) if a.rejection), None)
        return self._asked(Arrival(refused))

    def pose_topic(self, topic: str, types: tuple[str, ...]) -> str | None:
        """A pose topic's types as the live graph reports them: None when it carries exactly
        one pose type (its messages are then read as that type), else the counted reason."""
        with self._lock:
            return self._robot.topic_types(topic, tuple(types))

    def finish_drives(self) -> Arrival:
        """The end of a log (offline) or shutdown (live): drives under way are learned."""
        with self._lock:
            drives = self._robot.finish()
        return self._drives(drives)

    def set_world(self, world: World, frame_id: str = "map") -> bool:
        """A world as a World (False: the same one, or one world_policy skips)."""
        new = self._enter(world, frame_id)
        self._asked(Arrival())
        return new

    def _enter(self, world: World, frame_id: str) -> bool:
        """A new world: an earlier truth for it applies, held inputs are fed in their order.
        With world_policy all it joins the kept worlds (or one kept comes back) and the problem
        goes on; one that cannot join the union is refused, counted as an unusable world."""
        check_world(world)
        with self._lock:
            if world.world_id == self._world_id and self._world is not None:
                return False
            if not self._gate.admits(world.world_id, self._world is not None):
                return False
            refused = None if self._kept is None else self._kept.refusal(world)
            if refused is not None:
                self._gate.unusable("world", f"{world.world_id[:64]!r}: {refused}")
                return False
            switching = self._world is not None
        if switching and self.on_world_change is not None:
            self.on_world_change(self)
        with self._lock:
            joined = self._kept is not None and switching
            if joined:
                part = self._kept.join(world, frame_id, Holdout(self.config.validation.holdout,
                                                                self.config.seed))
                world, frame_id = part.world, part.frame_id  # a kept world as it was kept
            self._world, self._world_id, self._frame_id = world, world.world_id, frame_id
            self._features = world.feature_matrix
            held = self._gate.enter(world.world_id, joined=joined)
            if joined:
                self._counts, self._holdout = part.counts, part.holdout
                self._reward, self._variance = part.reward, part.variance
            else:
                self._forget()
            self._truth.enter(world)
            drives = self._robot.enter(frame_id, world.geometry)
        for kind, item in held:
            self._learn(Read("demonstration" if kind == "demo" else "drive", item))
        self._drives(drives)
        return True

    def add(self, states: Any, actions: Any, proficiency: float, world_id: str | None = None,
            key: tuple[str, int] | None = None, demonstrator: str | None = None,
            ) -> Rejection | None:
        """One demonstration as arrays (core types in): the rules of a Demonstration message;
        key (demonstrator id, sequence) for duplicates, demonstrator for a keyless group."""
        with self._lock:
            rejection = self._accept(states, actions, proficiency, world_id, key, demonstrator)
        self._asked(Arrival())
        return rejection

    def _accept(self, states: Any, actions: Any, proficiency: float, world_id: str | None,
                key: tuple[str, int] | None = None, demonstrator: str | None = None,
                goal: int | None = None, *, hold: bool = True) -> Rejection | None:
        """Judge one demonstration and fold it in, or hold it out (`hold`: the holdout draws
        for it; a drive's pieces were drawn for as one); the caller holds the lock."""
        if self._counts is None:
            return self._gate.reject("no world: demonstration arrived before any world")
        levels = None if self._kept is None else self._kept.levels()
        judged = self._gate.judge(states, actions, proficiency, world_id, key, demonstrator,
                                  self._counts, goal, levels)
        if isinstance(judged, Rejection):
            return judged
        if hold and self._holdout.takes(self._world, [(judged.states, judged.actions)],
                                        judged.proficiency, judged.goal):
            return None
        self._counts.add(judged)
        self._schedule.accepted()
        return None

    # ---------------------------------------------------------------------- problem
    def _forget(self) -> None:
        """A fresh problem in the current world (its running fits stop); lock held."""
        self._problem += 1
        self._stop_fits.set()
        self._stop_fits = threading.Event()
        mdp = self._world.mdp
        self._counts = DemonstrationCounts(mdp.n_states, mdp.n_actions, mdp.discount)
        self._last_fit = self._reward = self._variance = None
        self._history = []
        self._schedule.forget()
        self._gate.forget()
        self._holdout.forget()
        if self._kept is not None:  # world_policy all: the current world is the only one kept
            self._kept.clear()
            part = self._kept.join(self._world, self._frame_id, self._holdout)
            part.counts = self._counts

    def _total(self) -> int:
        """The problem's demonstrations (with world_policy all, every kept world's); lock held."""
        if self._kept is not None:
            return sum(self._kept.totals().values())
        return 0 if self._counts is None else self._counts.total

    def reset(self) -> int:
        """Forget every demonstration of the current world (it stays; with world_policy all,
        every kept world's, and only the current one stays); returns how many."""
        with self._lock:
            forgotten = self._total()
            if self._world is not None:
                self._forget()
            return forgotten

    def cancel(self) -> None:
        """Stop a running fit now (shutdown); the learner stays usable."""
        with self._lock:
            self._stop_fits.set()
            self._stop_fits = threading.Event()

    def retune(self, policy: RefitPolicy) -> None:
        """New refit settings (a live parameter change): the next decisions follow them."""
        with self._lock:
            self.config = dataclasses.replace(self.config, refit=policy)
            self._schedule.policy = policy

    def demonstrations(self) -> DemonstrationCounts | None:
        """A copy of the current world's counts (None before any world)."""
        with self._lock:
            return None if self._counts is None else self._counts.copy()

    def state(self) -> LearnerState:
        """A consistent copy of the learner, taken under its lock."""
        with self._lock:
            counts, (truth, given) = self._counts, self._truth.current()
            kept = self._kept is not None and self._kept.union is not None
            if kept:
                levels, numbers = self._kept.groups()  # the union's, no counts merged
            elif counts is None:
                levels, numbers = np.zeros(0), np.zeros(0, np.int64)
            else:
                levels, numbers = counts.proficiencies, counts.n_demonstrations
            return LearnerState(
                world=self._world, world_id=self._world_id, frame_id=self._frame_id,
                true_reward=truth, true_reward_given=given,
                reward=self._reward, variance=self._variance, last_fit=self._last_fit,
                history=tuple(self._history),
                proficiencies=levels, counts=numbers,
                accepted_since_fit=self._schedule.new,
                last_cold_demonstrations=self._schedule.last_cold, **self._gate.records(),
                robot_log=self._robot.records(), held_out=tuple(self._holdout.kept),
                worlds=self._kept.totals() if kept else {},
                fitted_on=self._fitted_on if self._last_fit is not None else None)

    # ------------------------------------------------------------------------ refit
    def refit_wanted(self, *, requested: bool = False, idle_seconds: float = 0.0) -> bool:
        """Whether to refit now (RefitSchedule.wanted): asked for, due by count, or idle for
        refit_period with new demonstrations; never below min_demonstrations."""
        with self._lock:
            return self._counts is not None and self._schedule.wanted(
                self._total(), requested=requested, fitted=bool(self._history),
                idle_seconds=idle_seconds)

    def refit(self) -> Refit:
        """Fit on everything accepted so far, warm-started from the last good fit where the
        refit policy allows; a failed refit keeps the last reward and says why."""
        started = time.perf_counter()
        with self._lock:
            if self._world is None or self._counts is None or self._features is None:
                return Refit(RefitReport(False, "no world yet", 0, 0.0))
            self._schedule.started()
            union, features, counts, last = self._problem_now()
            warm = self._schedule.warm(last is not None, counts.total)
            judging = self.config.validation.select == "held_out" and self._holdout.kept
            job = RefitJob(self._world, self._world_id, self._frame_id, features, counts,
                           last, warm, self._problem, self._stop_fits, self._reward,
                           self._variance, tuple(self._holdout.kept) if judging else (), union,
                           0 if union is None else self._kept.index(self._world_id))
        try:
            with cancellable(job.stop):
                refit = self._fit(job, started)
        except FitCancelled:
            refit = job.kept("fit cancelled (a new world, a reset or shutdown); kept the last "
                             "reward", started)
        with self._lock:
            if job.problem == self._problem:
                self._history.append(refit.report)
        return refit

    def _problem_now(self) -> tuple[WorldUnion | None, np.ndarray, DemonstrationCounts,
                                    FitResult | None]:
        """What a refit fits (the union of the kept worlds with world_policy all, else the
        world), its features, a copy of its counts and the fit it may start from: none when
        the kept worlds are not those of the last fit (a world joined: the model's states and
        rows changed, so the refit is cold); lock held."""
        if self._kept is None:
            return None, self._features, self._counts.copy(), self._last_fit
        union = self._kept.union
        last = self._last_fit
        if last is not None and self._fitted_on is not union:
            last = None
        return union, union.feature_matrix, self._kept.counts(), last

    def _fitted_union(self, job: RefitJob, result: FitResult) -> RefitJob:
        """A good fit on the kept worlds: each takes its part, and the refit is the current
        world's where it was among them (another came back during the fit); lock held."""
        self._fitted_on = job.union
        self._kept.fitted(job.union, result.reward, result.variance)
        part = self._kept.parts[self._world_id]
        self._reward, self._variance = part.reward, part.variance
        ids = [world.world_id for world in job.union.worlds]
        if self._world_id == job.world_id or self._world_id not in ids:
            return job
        return job._replace(world=self._world, world_id=self._world_id,
                            frame_id=self._frame_id, index=ids.index(self._world_id))

    def _fit(self, job: RefitJob, started: float) -> Refit:
        chosen = job.run(self.config, started)
        if isinstance(chosen, Refit):
            return chosen
        result = chosen.result
        with self._lock:
            if job.problem != self._problem:
                return job.kept("world changed or demonstrations were reset during the fit; "
                                "result dropped", started)
            self._last_fit, self._reward, self._variance = result, result.reward, result.variance
            if job.union is not None:
                job = self._fitted_union(job, result)
            self._schedule.fitted(job.counts.total, warm=chosen.warm)
            truth = self._truth.current()[0] if job.world is self._world else None
        evd, evd_soft = self._truth.evd(job.world, job.own(result.reward), truth)
        return job.done(RefitReport(True, "ok", job.counts.total, time.perf_counter() - started,
                                    result.iterations, result.objective, result.converged, evd,
                                    evd_soft, "warm" if chosen.warm else "cold", chosen.nll,
                                    chosen.compared), result)
