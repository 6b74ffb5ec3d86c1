"""What an OnlineLearner tells the world, as frozen values: what an input did (Arrival), what a
refit did (Refit: its report with the reward it leaves), and the learner as a whole (LearnerState,
taken under the learner's lock, so every field belongs to the same moment)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.results import FitResult
from lirl_ros.core.worlds.world import World

__all__ = ["Arrival", "LearnerState", "Refit", "RefitReport", "Rejection"]


@dataclass(frozen=True)
class Rejection:
    """Why an input was refused; its reason's text before the first colon is its class (the
    counter it is counted under)."""

    reason: str


@dataclass(frozen=True)
class Arrival:
    """What one input did: a refused demonstration or drive (``rejection``), one held until a
    world comes (``held``), a world built (``world``, ``new`` when it started a new problem),
    or why a world or true reward could not be used (``problem``). ``due``: the refit policy's
    count rule asks for a refit now (asked once per arrival)."""

    rejection: Rejection | None = None
    held: bool = False
    world: World | None = None
    new: bool = False
    problem: str = ""
    due: bool = False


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
    start: str = ""  # how the published fit started: "warm" (from the last fit) or "cold"
    held_out_nll: float = float("nan")  # its held-out NLL per step (select=held_out)
    compared: int = 0  # fits this refit ran and chose among (2: a warm and a cold one)


@dataclass(frozen=True)
class Refit:
    """A refit's report together with the reward it leaves for its problem (the new one, or
    the last good one when this refit failed; None before any good fit) and that problem's
    world, so a publisher never pairs a report with another refit's reward."""

    report: RefitReport
    reward: np.ndarray | None = None
    variance: np.ndarray | None = None
    world: World | None = None
    world_id: str = ""
    frame_id: str = ""
    fit: FitResult | None = None  # the fit that gave `reward` (its model: the map-cell reward)
    #: The model's feature names and trained ranges where they are not the world's (a fit on
    #: several worlds, world_policy all); None: the world's own.
    feature_names: tuple[str, ...] | None = None
    feature_ranges: np.ndarray | None = None


@dataclass(frozen=True)
class LearnerState:
    """A consistent copy of the learner: its world, what it learned and every input counter."""

    world: World | None
    world_id: str
    frame_id: str  # the world's frame (a map's header.frame_id)
    true_reward: np.ndarray | None
    true_reward_given: bool  # a true reward message for this world was applied
    reward: np.ndarray | None  # the last good fit's
    variance: np.ndarray | None
    last_fit: FitResult | None
    history: tuple[RefitReport, ...]  # every refit of this problem, oldest first
    proficiencies: np.ndarray  # the proficiency groups ...
    counts: np.ndarray  # ... and their demonstrations
    n_pending: int  # inputs held until the first world arrives
    accepted_since_fit: int
    last_cold_demonstrations: int  # demonstrations of the last cold fit
    rejected: Mapping[str, int]  # refused inputs by reason class
    last_rejection: str
    unusable_worlds: tuple[str, ...]  # why each refused world message was refused
    ignored_worlds: Mapping[str, int]  # world id -> messages world_policy skipped
    path_cuts: Mapping[str, int]  # why parts of drives were cut, and how often
    robot_log: Mapping[str, int]  # a robot log's refusals, held poses and drive cuts by reason
    held_out: tuple[Any, ...] = ()  # held-out drive pieces (core.worlds.validation.HeldOutDrive)
    #: With world_policy all, every kept world's demonstrations (world id -> count, in the
    #: order they came; counts and proficiencies are then all of them together); else empty.
    worlds: Mapping[str, int] = field(default_factory=dict)
    fitted_on: Any = None  # with world_policy all, the WorldUnion last_fit learned on

    @property
    def n_demonstrations(self) -> int:
        return int(np.sum(self.counts))

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    @property
    def last_good(self) -> RefitReport | None:
        return next((report for report in reversed(self.history) if report.ok), None)

    def proficiency_estimates(self) -> dict[str, dict[str, Any]]:
        """The last fit's estimated proficiency per demonstrator (given label, estimate, std,
        demonstrations), with estimate_proficiency; empty otherwise."""
        last = self.last_fit
        return dict(last.info.get("proficiency_estimates") or {}) if last is not None else {}
