"""When a refit runs and how it starts: the one rule the learner node's worker, offline replay
and the active bench share, so the same inputs refit at the same counts everywhere.

A RefitSchedule follows one problem (a world, until a reset): every arrival that accepted
demonstrations asks the count rule once (``accepted``), a refit that starts takes them
(``started``), and ``warm``/``fitted`` keep the cold-refit rule (docs/lirl.md, "Warm starts in
the online learner" and "A steadier live estimate"). Not thread-safe: OnlineLearner calls it
under its lock. A RefitJob is what one refit takes from the learner, so it fits outside the lock.
"""

from __future__ import annotations

import threading
import time
from typing import NamedTuple

import numpy as np

from lirl_ros.core.algorithms.lirl.model import LIRLModel
from lirl_ros.core.algorithms.registry import fit, takes_option
from lirl_ros.core.algorithms.results import FitResult, LinearRewardModel
from lirl_ros.core.algorithms.step_scale import start_scale, with_scaled_steps
from lirl_ros.core.algorithms.transfer import feature_ranges
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.goals import demonstrator_options, uses_goal_model
from lirl_ros.core.online.config import LearnerConfig, RefitPolicy
from lirl_ros.core.online.state import Refit, RefitReport
from lirl_ros.core.worlds.coarse import coarse_counts, coarse_world
from lirl_ros.core.worlds.union import WorldUnion, by_world
from lirl_ros.core.worlds.validation import HeldOutDrive, held_out_nll
from lirl_ros.core.worlds.world import World

__all__ = ["Chosen", "RefitJob", "RefitSchedule", "count_due", "fit_on_world",
           "warm_start_allowed"]


def count_due(policy: RefitPolicy, new: int, total: int) -> bool:
    """Whether `new` demonstrations accepted since the last fit (of `total`) call for a refit:
    refit_every_n of them (0 = never), or with early_refits the total reaching 1, 2, 4, ... up
    to refit_every_n, so the first estimates come at once and the curve shows learning."""
    every = policy.refit_every_n
    if new <= 0 or every <= 0:
        return False
    if every <= new:
        return True
    return policy.early_refits and total <= every and total & (total - 1) == 0


def warm_start_allowed(policy: RefitPolicy, n_demonstrations: int, last_cold: int) -> bool:
    """Whether a refit on n demonstrations may continue from the last fit, given the
    demonstrations of the last cold fit (cold_refit_growth, cold_refits_until)."""
    growth, until = policy.cold_refit_growth, policy.cold_refits_until
    return (growth <= 0 or n_demonstrations < growth * max(last_cold, 1)
            or 0 < until <= last_cold)


class RefitSchedule:
    """The refit state of one problem: demonstrations since the last fit, whether the count
    rule asked for a refit, and the demonstrations of the last cold fit."""

    def __init__(self, policy: RefitPolicy) -> None:
        self.policy = policy
        self.new = 0  # demonstrations accepted since the last refit started
        self.due = False  # the count rule asked for a refit that has not started yet
        self.last_cold = 0  # demonstrations of the last cold fit

    def forget(self) -> None:
        """A new problem: nothing accepted, nothing due, no cold fit yet."""
        self.new, self.due, self.last_cold = 0, False, 0

    def accepted(self) -> None:
        """One more demonstration accepted."""
        self.new += 1

    def ask(self, total: int) -> bool:
        """The count rule, asked once per arrival (`total` demonstrations now): whether a
        refit is due; it stays due until one starts."""
        if self.new > 0 and not self.due:
            self.due = (total >= self.policy.min_demonstrations
                        and count_due(self.policy, self.new, total))
        return self.due

    def wanted(self, total: int, *, requested: bool, fitted: bool, idle_seconds: float) -> bool:
        """Whether to refit now: asked for (with anything new, or nothing fitted yet), due by
        the count rule, or refit_period seconds idle with new demonstrations; never below
        min_demonstrations."""
        if total < self.policy.min_demonstrations:
            return False
        if requested:
            return self.new > 0 or not fitted
        if self.new == 0:
            return False
        period = self.policy.refit_period
        return self.due or (period > 0 and idle_seconds >= period)

    def started(self) -> None:
        """A refit took everything accepted so far."""
        self.new, self.due = 0, False

    def warm(self, has_previous: bool, total: int) -> bool:
        """Whether this refit continues from the previous fit (warm_start and the cold rule)."""
        return (self.policy.warm_start and has_previous
                and warm_start_allowed(self.policy, total, self.last_cold))

    def fitted(self, total: int, warm: bool) -> None:
        """A refit on `total` demonstrations succeeded (a cold one restarts the growth count)."""
        if not warm:
            self.last_cold = total


#: What a fit's info says of its coarse start: the coarse cell (m), its fit's seconds and the
#: step cost scale the fine fit started at.
COARSE_INFO = ("coarse_start", "coarse_seconds", "coarse_step_scale")


def fit_on_world(config: LearnerConfig, world: World, features: np.ndarray,
                 counts: DemonstrationCounts, init: FitResult | None = None) -> FitResult:
    """The learner's fit of one world's counts: warm from `init` where given; a cold fit of
    goal-directed drives on a map finer than refit.coarse_start starts from a fit on the coarse
    cells, its step costs scaled to the map's (core.worlds.coarse, core.algorithms.step_scale;
    its cell and seconds in the result's info) and refined by at most refit.coarse_refine
    iterations on the map's cells, or cold where that start is refused."""
    options = dict(config.fit_options)
    coarse = None if init is not None else _coarse_start(config, world, features, counts)
    if init is not None or coarse is not None:
        options["init"] = init if init is not None else coarse
    cold_options = dict(options)
    refine = config.refit.coarse_refine
    capped = coarse is not None and refine > 0 and takes_option(config.algorithm,
                                                                "max_iterations")
    if capped:
        options["max_iterations"] = refine
    try:
        result = fit(config.algorithm, world.mdp, features, counts, seed=config.seed, **options)
    except FloatingPointError:
        if coarse is None:
            raise
        coarse = None  # the scaled start left float range here: start cold, as without one
        cold_options.pop("init")
        result = fit(config.algorithm, world.mdp, features, counts, seed=config.seed,
                     **cold_options)
    if coarse is not None:
        result.info.update({key: coarse.info[key] for key in COARSE_INFO})
        if capped:
            result.info["coarse_refine"] = refine
    return result


def _coarse_start(config: LearnerConfig, world: World, features: np.ndarray,
                  counts: DemonstrationCounts) -> FitResult | None:
    """The start a cold fit takes from a coarse fit, or None: no coarse start here (not a
    goal-conditioned fit on a fine map), or the coarse problem could not be fitted (then the
    fit starts cold, as without one)."""
    coarse = coarse_world(world, config.refit.coarse_start)
    demonstrator = demonstrator_options(config.fit_options)
    if coarse is None or not takes_option(config.algorithm, "demonstrator_model") or not (
            uses_goal_model(counts, demonstrator)):
        return None
    started = time.perf_counter()
    try:
        result = fit(config.algorithm, coarse.mdp, coarse.feature_matrix,
                     coarse_counts(world, coarse, counts), seed=config.seed,
                     **config.fit_options)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, ArithmeticError):
        return None
    if not np.all(np.isfinite(result.reward)):
        return None
    if not isinstance(result.model, (LIRLModel, LinearRewardModel)):
        return None  # per-state rewards: nothing to predict the map's cells with
    predicted = result.model.predict(features)
    factor = coarse.geometry.resolution / world.geometry.resolution
    alpha = start_scale(predicted, world.mdp, counts, demonstrator, factor)
    start = with_scaled_steps(result, alpha, features)
    if start is not None:
        start.info.update(coarse_start=coarse.geometry.resolution,
                          coarse_seconds=time.perf_counter() - started, coarse_step_scale=alpha)
    return start


class RefitJob(NamedTuple):
    """What one refit takes from the learner, copied under its lock."""

    world: World
    world_id: str
    frame_id: str
    features: np.ndarray
    counts: DemonstrationCounts
    last: FitResult | None  # the last fit of these worlds (None: none, or another union's)
    warm: bool  # the schedule's start: from `last` (warm) or cold
    problem: int  # the problem's number: a fit of an older one is dropped
    stop: threading.Event  # set when the problem changes: its fit stops
    reward: np.ndarray | None  # what the problem holds now (kept if this refit fails)
    variance: np.ndarray | None
    #: With select=held_out, the held-out demonstrations that choose between a warm and a cold
    #: fit (the warm one from `last`); empty: the one fit the schedule says.
    held: tuple[HeldOutDrive, ...] = ()
    #: With world_policy all: the union the fit learns on (`features` and `counts` are its),
    #: `world` being its world number `index`; None: the fit is on `world` alone.
    union: WorldUnion | None = None
    index: int = 0

    def own(self, values: np.ndarray | None) -> np.ndarray | None:
        """Per-state values of the fit (a reward, a variance) on the job's world alone."""
        if values is None or self.union is None:
            return values
        return np.asarray(values)[self.union.states(self.index)].copy()

    def done(self, report: RefitReport, result: FitResult | None = None) -> Refit:
        """The Refit of this job: the new reward with a good report, else the one it kept
        (on a union, the job's world's part, with the model's feature names and ranges)."""
        reward, variance = (self.reward, self.variance) if result is None else (
            self.own(result.reward), self.own(result.variance))
        names, ranges = ((None, None) if self.union is None else
                         (self.union.feature_names, feature_ranges(self.union)))
        return Refit(report, reward, variance, self.world, self.world_id, self.frame_id,
                     self.last if result is None else result, names, ranges)

    def kept(self, message: str, started: float) -> Refit:
        """A refit that changed nothing: the problem keeps the reward it had."""
        seconds = time.perf_counter() - started
        return self.done(RefitReport(False, message, self.counts.total, seconds))

    def run(self, config: LearnerConfig, started: float) -> Chosen | Refit:
        """The fit this job publishes, or the Refit that kept the last reward (no
        demonstrations, a failed fit, a non-finite reward). Without held-out demonstrations
        it is the one fit the schedule asked for (from `last` where warm); with them a warm
        and a cold fit are both run and the likelier on the held-out ones is chosen."""
        if self.counts.total == 0:
            return self.done(RefitReport(False, "no demonstrations yet", 0, 0.0))
        warm = self.warm  # the schedule warms only where there is a last fit
        first = self._one(config, self.last if warm else None, started)
        if isinstance(first, Refit):
            return first
        if not self.held or self.last is None:
            return Chosen(first, warm)
        second = self._one(config, None if warm else self.last, started)
        demonstrator = demonstrator_options(config.fit_options)
        fits = [Chosen(first, warm)]
        if not isinstance(second, Refit):
            fits.append(Chosen(second, not warm))
        judged = [c._replace(nll=held_out_nll(self.world, self.own(c.result.reward),
                                              list(self.held),
                                              demonstrator), compared=len(fits))
                  for c in fits]
        # The first fit wins ties and NaN judgements: it is what the schedule asked for.
        return min(judged, key=lambda c: (not np.isfinite(c.nll), c.nll))

    def _one(self, config: LearnerConfig, init: FitResult | None,
             started: float) -> FitResult | Refit:
        """One fit of the job's counts (warm from `init` where given)."""
        options = dict(config.fit_options)
        if init is not None:
            options["init"] = init
        try:
            if self.union is None:
                result = fit_on_world(config, self.world, self.features, self.counts, init)
            else:  # world by world, as offline replay fits several maps
                with by_world(self.union):
                    result = fit(config.algorithm, self.union.mdp, self.features, self.counts,
                                 seed=config.seed, **options)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError, ArithmeticError) as error:
            return self.kept(f"fit failed, kept the last reward: {error}", started)
        if not np.all(np.isfinite(result.reward)):
            return self.kept("fit gave a non-finite reward, kept the last one", started)
        return result


class Chosen(NamedTuple):
    """The fit a refit publishes: whether it started warm, its held-out NLL per step (NaN
    where nothing judged it) and how many fits were compared."""

    result: FitResult
    warm: bool
    nll: float = float("nan")
    compared: int = 1
