"""The learner's core: streamed demonstrations in, warm-started refits out. No ROS here.

The learner node and `lirl replay --offline` both drive this one class, so a recorded session
replayed offline learns exactly what the live learner learned. It validates every incoming
demonstration (rejecting, with a reason and a counter, instead of raising), folds accepted ones
into per-proficiency counts at once, and refits on demand from the last good solution. A fit
that fails or yields a non-finite reward keeps the previous reward and records why.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .algorithms import FitResult, fit
from .demos import Demonstration, DemonstrationCounts
from .evd import EVDReference
from .objectworld import ObjectWorld

__all__ = ["OnlineLearner", "RefitReport", "Rejection"]


@dataclass(frozen=True)
class Rejection:
    reason: str


@dataclass(frozen=True)
class RefitReport:
    """One refit: what it learned from, how it went, and its EVD when the truth is known."""

    ok: bool
    message: str
    n_demonstrations: int
    seconds: float
    iterations: int = 0
    objective: float = float("nan")
    converged: bool = False
    evd: float = float("nan")
    evd_soft: float = float("nan")


@dataclass
class OnlineLearner:
    """Aggregates demonstrations for one world and refits an IRL algorithm on request."""

    algorithm: str = "lirl"
    feature_kind: str = "binary"
    seed: int = 0
    options: dict[str, Any] = field(default_factory=dict)
    warm_start: bool = True
    #: Refit cold (restarts included, no warm start) whenever the demonstrations grew by this
    #: factor since the last cold fit; 0 = always warm after the first fit. A warm start from a
    #: fit on very few demonstrations is a poor basin for many more: on the default session's
    #: 16x16 world, LIRL refits every 8 demonstrations, all warm after a first fit on 1, stayed
    #: at EVD 7.3 up to 73 demonstrations, against 0.03-0.1 after a first fit on 8. Counting
    #: from the last *cold* fit keeps working however often the learner refits: a rule "more
    #: than doubled since the last fit" never fires at a refit every 2 demonstrations (the
    #: pipeline test stayed at EVD 6.3 with it), though on three default sessions (a refit
    #: every 8) it ended at 0.013 / 0.013 / 0.003 against this rule's 0.014 / 0.082 / 0.079.
    cold_refit_growth: float = 2.0

    def __post_init__(self) -> None:
        self._lock = threading.Lock()
        self.world: ObjectWorld | None = None
        self.world_id: str = ""
        self.features: np.ndarray | None = None
        self.true_reward: np.ndarray | None = None
        self._evd_reference: EVDReference | None = None  # of true_reward, built on first use
        self.counts: DemonstrationCounts | None = None
        self.last_fit: FitResult | None = None
        self.last_cold_demonstrations = 0  # demonstrations of the last cold fit
        self.reward: np.ndarray | None = None
        self.variance: np.ndarray | None = None
        self.rejected: Counter[str] = Counter()
        self.last_rejection = ""
        self.accepted_since_fit = 0
        self.history: list[RefitReport] = []

    # ----------------------------------------------------------------- inputs
    def set_world(self, world: ObjectWorld, world_id: str) -> bool:
        """Start a new problem for a new world; returns False if it is the same world."""
        with self._lock:
            if world_id == self.world_id and self.world is not None:
                return False
            self.world = world
            self.world_id = world_id
            self.features = world.features(self.feature_kind)
            self.true_reward = world.true_reward.copy()
            self._evd_reference = None
            mdp = world.mdp
            self.counts = DemonstrationCounts(mdp.n_states, mdp.n_actions, mdp.discount)
            self.last_fit = None
            self.last_cold_demonstrations = 0
            self.reward = None
            self.variance = None
            self.accepted_since_fit = 0
            self.history = []
            return True

    def set_true_reward(self, reward: np.ndarray, world_id: str) -> str | None:
        """Use a published true reward for EVD; returns why it was refused, or None."""
        reward = np.asarray(reward, dtype=np.float64)
        with self._lock:
            if self.world is None or world_id != self.world_id:
                return f"true reward for world {world_id!r} but the learner has {self.world_id!r}"
            if reward.shape != (self.world.n_states,) or not np.all(np.isfinite(reward)):
                return "true reward has the wrong size or non-finite values"
            self.true_reward = reward
            self._evd_reference = None
            return None

    def _reject(self, reason: str) -> Rejection:
        self.rejected[reason.split(":")[0]] += 1
        self.last_rejection = reason
        return Rejection(reason)

    def add(
        self, states: Any, actions: Any, proficiency: float, world_id: str | None = None
    ) -> Rejection | None:
        """Validate and fold in one demonstration; a Rejection says why it was refused."""
        with self._lock:
            if self.world is None or self.counts is None:
                return self._reject("no world: demonstration arrived before any world")
            if world_id is not None and world_id != self.world_id:
                return self._reject(
                    f"world mismatch: demonstration for {world_id!r}, learner has {self.world_id!r}"
                )
            try:
                proficiency = float(proficiency)
            except (TypeError, ValueError):
                return self._reject(f"bad proficiency: {proficiency!r} is not a number")
            if not math.isfinite(proficiency) or not -1.0 <= proficiency <= 1.0:
                return self._reject(
                    f"bad proficiency: {proficiency} is not a finite value in [-1, 1]"
                )
            states = np.asarray(states)
            actions = np.asarray(actions)
            if states.ndim != 1 or actions.ndim != 1 or len(states) != len(actions):
                return self._reject(
                    f"length mismatch: {states.size} states but {actions.size} actions"
                )
            if states.dtype.kind not in "iu" or actions.dtype.kind not in "iu":
                return self._reject("bad indices: states and actions must be integers")
            try:  # DemonstrationCounts.add validates against the MDP before it changes anything
                self.counts.add(Demonstration(states, actions, proficiency))
            except ValueError as error:
                return self._reject(f"bad indices: {error}")
            self.accepted_since_fit += 1
            return None

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    @property
    def n_demonstrations(self) -> int:
        return 0 if self.counts is None else self.counts.total

    def demonstrations_by_proficiency(self) -> tuple[np.ndarray, np.ndarray]:
        if self.counts is None:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        return self.counts.proficiencies, self.counts.n_demonstrations

    # ------------------------------------------------------------------ refit
    def warm_start_allowed(self, n_demonstrations: int, last_cold: int) -> bool:
        """Whether a refit on n demonstrations may continue from the last fit, given the
        demonstrations of the last cold fit (see cold_refit_growth)."""
        growth = self.cold_refit_growth
        return growth <= 0 or n_demonstrations < growth * max(last_cold, 1)

    def snapshot(
        self,
    ) -> tuple[ObjectWorld, np.ndarray, DemonstrationCounts, FitResult | None, int, str]:
        """A consistent copy of what a refit needs (with the demonstrations of the last cold
        fit), so fitting runs outside the lock."""
        with self._lock:
            if self.world is None or self.counts is None or self.features is None:
                raise RuntimeError("no world yet")
            self.accepted_since_fit = 0
            return (
                self.world,
                self.features,
                self.counts.copy(),
                self.last_fit,
                self.last_cold_demonstrations,
                self.world_id,
            )

    def refit(self) -> RefitReport:
        """Fit on everything accepted so far, warm-started from the last good fit."""
        started = time.perf_counter()
        try:
            world, features, counts, previous, last_cold, world_id = self.snapshot()
        except RuntimeError as error:
            return RefitReport(False, str(error), 0, 0.0)
        report = self._fit(world, features, counts, previous, last_cold, world_id, started)
        with self._lock:
            self.history.append(report)
        return report

    def _fit(
        self,
        world: ObjectWorld,
        features: np.ndarray,
        counts: DemonstrationCounts,
        previous: FitResult | None,
        last_cold: int,
        world_id: str,
        started: float,
    ) -> RefitReport:
        if counts.total == 0:
            return RefitReport(False, "no demonstrations yet", 0, 0.0)
        options = dict(self.options)
        warm = (
            self.warm_start
            and previous is not None
            and self.warm_start_allowed(counts.total, last_cold)
        )
        if warm:
            options["init"] = previous
        try:
            result = fit(self.algorithm, world.mdp, features, counts, seed=self.seed, **options)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError, ArithmeticError) as error:
            return RefitReport(
                False,
                f"fit failed, kept the last reward: {error}",
                counts.total,
                time.perf_counter() - started,
            )
        if not np.all(np.isfinite(result.reward)):
            return RefitReport(
                False,
                "fit gave a non-finite reward, kept the last one",
                counts.total,
                time.perf_counter() - started,
            )
        with self._lock:
            if world_id != self.world_id:
                return RefitReport(
                    False,
                    "world changed during the fit; result dropped",
                    counts.total,
                    time.perf_counter() - started,
                )
            self.last_fit = result
            if not warm:
                self.last_cold_demonstrations = counts.total
            self.reward = result.reward
            self.variance = result.variance
            reference, truth = self._evd_reference, self.true_reward
        if reference is None and truth is not None:  # solved outside the lock, kept for later
            reference = EVDReference(world.mdp, truth)
            with self._lock:
                if self.true_reward is truth:
                    self._evd_reference = reference
        evd = evd_soft = float("nan")
        if reference is not None:
            value = reference.of(result.reward)
            evd, evd_soft = value.hard, value.soft
        return RefitReport(
            True,
            "ok",
            counts.total,
            time.perf_counter() - started,
            result.iterations,
            result.objective,
            result.converged,
            evd,
            evd_soft,
        )
