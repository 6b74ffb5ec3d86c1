"""The learner's core: streamed demonstrations in, warm-started refits out. No ROS here.

The learner node and `lirl replay --offline` both drive this one class, and it owns every input
rule, so a recorded session replayed offline learns exactly what the live learner learned:
messages in (``receive_world``, ``receive_true_reward``, ``receive_demonstration``, which go
through lirl_ros.core.io.messages), a world switch starts a new problem, a true reward for a world
not yet seen waits for it, demonstrations before any world are held (a bounded number) until
one arrives, and every demonstration is validated (rejected with a reason and a counter,
unusable messages included, never raised). Accepted ones are folded into per-proficiency counts
at once; refits run on demand from the last good solution, and one that fails or yields a
non-finite reward keeps the previous reward and records why. The world is any
lirl_ros.core.worlds.world.World.
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.registry import check_options, fit, fit_inputs
from lirl_ros.core.algorithms.results import FitResult
from lirl_ros.core.engine.cancel import FitCancelled, cancellable
from lirl_ros.core.engine.demos import (
    PROFICIENCY_RESOLUTION,
    Demonstration,
    DemonstrationCounts,
    validate_demonstration,
)
from lirl_ros.core.engine.evd import EVDReference
from lirl_ros.core.io import messages
from lirl_ros.core.online.sequences import SeenSequences
from lirl_ros.core.worlds.mapinput import MapAssembler, MapSpec
from lirl_ros.core.worlds.world import World, check_world, start_distribution

__all__ = ["MapSpec", "OnlineLearner", "RefitReport", "Rejection", "WorldUpdate"]

#: Demonstrations held while no world has arrived; more are rejected ("no world").
MAX_PENDING = 10_000
#: And their size: held states, actions and path poses together (about 80 MB as int32 and
#: float64 pairs), so a few huge inputs cannot fill memory either.
MAX_PENDING_VALUES = 10_000_000


@dataclass(frozen=True)
class Rejection:
    reason: str


class _Refused(Exception):
    """An input refused while it was being held (the Rejection is already counted)."""

    def __init__(self, rejection: Rejection) -> None:
        super().__init__(rejection.reason)
        self.rejection = rejection


@dataclass(frozen=True)
class WorldUpdate:
    """What a received world did: started a new problem, repeated the current one, or was
    refused (``problem`` says why)."""

    world: World | None
    new: bool = False
    problem: str = ""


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
    seed: int = 0
    options: dict[str, Any] = field(default_factory=dict)
    warm_start: bool = True
    #: Refit cold (restarts, no warm start) whenever the demonstrations grew by this factor
    #: since the last cold fit; 0 = always warm after the first fit (docs/lirl.md, "Warm
    #: starts in the online learner").
    cold_refit_growth: float = 2.0
    #: No cold refit once this many demonstrations were fitted cold: from then on every refit
    #: continues the last fit, so the estimate follows one posterior mode as data arrive
    #: instead of jumping between modes that restarts find; 0 = no limit (docs/lirl.md,
    #: "A steadier live estimate").
    cold_refits_until: int = 16
    #: Called with the learner just before a new world replaces the current one (offline
    #: replay's final refit of the old world).
    on_world_change: Callable[[OnlineLearner], None] | None = None
    #: With a MapSpec the world comes from map and layer messages (receive_map,
    #: receive_layer) and drives from paths (receive_path, receive_path_demonstration).
    map_spec: MapSpec | None = None
    #: Limits that keep a hostile or careless sender from taking the learner down
    #: (docs/architecture.md, "Input limits"): the largest objectworld side and map (cells)
    #: built at all, the longest demonstration (steps), the proficiency grid (labels are
    #: rounded to it, so a refit costs at most one solve per grid point) and the most
    #: proficiency groups one world may have.
    max_world_size: int = 128
    max_map_cells: int = 250_000
    max_demonstration_length: int = 10_000
    proficiency_resolution: float = 0.01
    max_proficiency_groups: int = 16
    #: Which world to learn in: "latest" (a new world id starts a new problem), "first" (the
    #: first world stays; others are counted and ignored) or one world id.
    world_policy: str = "latest"

    def __post_init__(self) -> None:
        """ValueError for an unknown algorithm, an option it does not take or a bad limit."""
        check_options(self.algorithm, self.options)
        if int(self.cold_refits_until) < 0:
            raise ValueError(f"cold_refits_until must be at least 0, got "
                             f"{self.cold_refits_until}")
        for name in ("max_world_size", "max_map_cells", "max_demonstration_length",
                     "max_proficiency_groups"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not 0.0 < self.proficiency_resolution <= 1.0:
            raise ValueError(f"proficiency_resolution must lie in (0, 1], got "
                             f"{self.proficiency_resolution}")
        if not self.world_policy:
            raise ValueError("world_policy must be 'latest', 'first' or a world id")
        self._lock = threading.Lock()
        self.world: World | None = None
        self.world_id: str = ""
        self.features: np.ndarray | None = None
        self.true_reward: np.ndarray | None = None
        self.true_reward_given = False  # a true reward message for this world was applied
        self._pending_truth: tuple[str, np.ndarray] | None = None  # for a world not yet seen
        # Inputs before the first world, in order: ("demo", ReceivedDemonstration) or
        # ("path", (ReceivedPath, proficiency, demonstrator_id)).
        self._pending: list[tuple[str, Any]] = []
        self._pending_values = 0  # their size (see MAX_PENDING_VALUES)
        self.frame_id = ""  # the current world's frame (a map's header.frame_id)
        self._assembler = (None if self.map_spec is None
                           else MapAssembler(self.map_spec, self.max_map_cells))
        self.path_cuts: Counter[str] = Counter()  # why parts of paths were cut, and how often
        self._evd_reference: EVDReference | None = None  # of true_reward, built on first use
        self.counts: DemonstrationCounts | None = None
        self.last_fit: FitResult | None = None
        self.last_cold_demonstrations = 0  # demonstrations of the last cold fit
        self.reward: np.ndarray | None = None
        self.variance: np.ndarray | None = None
        self.rejected: Counter[str] = Counter()
        self.unusable_worlds: list[str] = []  # why each refused world message was refused
        self.ignored_worlds: Counter[str] = Counter()  # world id -> messages world_policy skipped
        self._seen = SeenSequences()  # (demonstrator, sequence) pairs of this world
        self._demonstrators: set[str] = set()  # with estimate_proficiency: this world's groups
        #: LIRL learns each demonstrator's proficiency: groups by demonstrator id, NaN labels
        self.estimating = fit_inputs(self.algorithm, self.options).groups_by_demonstrator
        self.last_rejection = ""
        self.accepted_since_fit = 0
        self.history: list[RefitReport] = []
        self._problem = 0  # counts new worlds and resets: a fit of an older one is dropped
        self._stop_fits = threading.Event()  # set when the problem changes: its fits stop

    # --------------------------------------------------------------- messages in
    def receive_world(self, msg: Any) -> WorldUpdate:
        """A world message: a new problem when its id is new; unusable ones are listed."""
        try:
            world = messages.world_from_msg(msg, self.max_world_size)
        except (ValueError, TypeError, MemoryError) as error:
            problem = f"{str(getattr(msg, 'world_id', '?'))[:64]!r}: {error}"
            with self._lock:
                self.unusable_worlds.append(problem)
            return WorldUpdate(None, problem=problem)
        frame_id = str(getattr(getattr(msg, "header", None), "frame_id", "")) or "map"
        return WorldUpdate(world, new=self.set_world(world, frame_id))

    def receive_true_reward(self, msg: Any) -> str | None:
        """A true reward message (for EVD); returns why it was refused, or None."""
        try:
            received = messages.reward_from_msg(msg)
        except (ValueError, TypeError) as error:
            return f"unusable true reward: {error}"
        return self.set_true_reward(received.reward, received.world_id)

    def receive_demonstration(self, msg: Any) -> Rejection | None:
        """A demonstration message; a Rejection says why it was refused (never raises).

        Before any world it is held (None), up to MAX_PENDING.
        """
        try:
            received = messages.demonstration_from_msg(msg)
            if self._hold("demo", received, received.states.size + received.actions.size):
                return None
            return self.add(received.states, received.actions, received.proficiency,
                            received.world_id, key=(received.demonstrator_id, received.sequence))
        except _Refused as refused:
            return refused.rejection
        except Exception as error:  # noqa: BLE001 - input never takes the learner down
            with self._lock:
                return self._reject(f"unusable message ({type(error).__name__}): {error}")

    def _hold(self, kind: str, item: Any, values: int) -> bool:
        """Keep an input of `values` numbers that came before any world; False once there is
        one."""
        with self._lock:
            if self.world is not None:
                return False
            if len(self._pending) >= MAX_PENDING:
                raise _Refused(self._reject(
                    f"no world: input arrived before any world and {MAX_PENDING} are held "
                    "already"
                ))
            if self._pending_values + values > MAX_PENDING_VALUES:
                raise _Refused(self._reject(
                    f"no world: input arrived before any world and holding its {values} "
                    f"values would pass the {MAX_PENDING_VALUES} held values allowed"
                ))
            self._pending.append((kind, item))
            self._pending_values += values
            return True

    # ------------------------------------------------------------------ map worlds in
    def receive_map(self, msg: Any) -> WorldUpdate:
        """The map (nav_msgs/OccupancyGrid): with every layer present, a MapWorld."""
        return self._grid_input(None, msg)

    def receive_layer(self, name: str, msg: Any) -> WorldUpdate:
        """A feature layer (nav_msgs/OccupancyGrid of the map's geometry), by its name."""
        return self._grid_input(name, msg)

    def _grid_input(self, name: str | None, msg: Any) -> WorldUpdate:
        if self._assembler is None:
            what = "map" if name is None else f"layer {name!r}"
            return self._unusable(f"{what}: this learner takes no map (no map_spec)")
        assembly = (self._assembler.map(msg) if name is None
                    else self._assembler.layer(name, msg))
        if assembly.problem:
            return self._unusable(assembly.problem)
        if assembly.world is None:
            return WorldUpdate(None)  # waiting for the rest
        return WorldUpdate(assembly.world, new=self.set_world(assembly.world, assembly.frame_id))

    def _unusable(self, problem: str) -> WorldUpdate:
        with self._lock:
            self.unusable_worlds.append(problem)
        return WorldUpdate(None, problem=problem)

    def receive_path(self, msg: Any, proficiency: float, demonstrator_id: str) -> Rejection | None:
        """A drive as nav_msgs/Path with the proficiency of its topic; cut into demonstrations
        on the map world (pieces off the map or through obstacles are cut and counted)."""
        try:
            received = messages.path_from_msg(msg)
            return self._path(received, proficiency, demonstrator_id)
        except _Refused as refused:
            return refused.rejection
        except Exception as error:  # noqa: BLE001 - input never takes the learner down
            with self._lock:
                return self._reject(f"unusable path ({type(error).__name__}): {error}")

    def receive_path_demonstration(self, msg: Any) -> Rejection | None:
        """A PathDemonstration: a drive with its own proficiency and demonstrator id."""
        try:
            received, proficiency, demonstrator_id, sequence = (
                messages.path_demonstration_from_msg(msg))
            return self._path(received, proficiency, demonstrator_id, (demonstrator_id, sequence))
        except _Refused as refused:
            return refused.rejection
        except Exception as error:  # noqa: BLE001 - input never takes the learner down
            with self._lock:
                return self._reject(f"unusable path ({type(error).__name__}): {error}")

    def _path(
        self, received: messages.ReceivedPath, proficiency: float, demonstrator_id: str,
        key: tuple[str, int] | None = None,
    ) -> Rejection | None:
        """Cut a drive into demonstrations; a PathDemonstration's key enters the duplicate
        record once the drive met a world (held or not), whatever its pieces' fate."""
        if self._hold("path", (received, proficiency, demonstrator_id, key), received.xy.size):
            return None
        if key is not None:
            with self._lock:
                if key in self._seen:
                    return self._reject(f"duplicate: {key[0][:64]!r} #{key[1]} was received "
                                        "already")
                self._seen.add(key)
        world = self.world
        convert = getattr(world, "path_to_demonstrations", None)
        with self._lock:
            if convert is None:
                return self._reject("no map: paths are learned on a map world only")
            if received.frame_id != self.frame_id:
                return self._reject(
                    f"frame mismatch: path in {received.frame_id!r}, the map in "
                    f"{self.frame_id!r}"
                )
            if received.xy.shape[0] == 0:
                return self._reject("empty path: no poses")
        spec = self.map_spec or MapSpec()
        conversion = convert(received.xy, min_steps=spec.min_steps)
        with self._lock:
            self.path_cuts.update(conversion.cuts)
        rejection = None
        for states, actions in conversion.demonstrations:
            rejection = self.add(states, actions, proficiency, None,
                                 demonstrator=demonstrator_id) or rejection
        if not conversion.demonstrations:
            reasons = ", ".join(f"{n} {r}" for r, n in sorted(conversion.cuts.items()))
            with self._lock:
                return self._reject(f"path unusable: no piece of {spec.min_steps} steps "
                                    f"({reasons or 'nothing left'})")
        return rejection

    # ------------------------------------------------------------------ core types in
    def set_world(self, world: World, frame_id: str = "map") -> bool:
        """Start a new problem for a new world; returns False if it is the same world.

        A true reward that arrived for it earlier is applied, and demonstrations held before
        the first world are fed in their order of arrival.
        """
        check_world(world)
        with self._lock:
            if world.world_id == self.world_id and self.world is not None:
                return False
            policy = self.world_policy
            if policy != "latest" and (
                (policy == "first" and self.world is not None)
                or (policy != "first" and world.world_id != policy)
            ):
                self.ignored_worlds[world.world_id[:64]] += 1
                return False
            switching = self.world is not None
        if switching and self.on_world_change is not None:
            self.on_world_change(self)
        with self._lock:
            self.world = world
            self.world_id = world.world_id
            self.frame_id = frame_id
            self.features = world.feature_matrix
            truth = world.true_reward
            self.true_reward = None if truth is None else np.array(truth, dtype=np.float64)
            self.true_reward_given = False
            self._evd_reference = None
            self._forget_demonstrations()
            pending_truth, self._pending_truth = self._pending_truth, None
            held, self._pending, self._pending_values = self._pending, [], 0
            self.path_cuts = Counter()
        if pending_truth is not None:
            if pending_truth[0] == world.world_id:
                self.set_true_reward(pending_truth[1], pending_truth[0])
            else:
                self._pending_truth = pending_truth
        for kind, item in held:
            if kind == "demo":
                self.add(item.states, item.actions, item.proficiency, item.world_id,
                         key=(item.demonstrator_id, item.sequence))
            else:
                self._path(*item)
        return True

    def set_true_reward(self, reward: np.ndarray, world_id: str) -> str | None:
        """Use a published true reward for EVD; returns why it was refused, or None.

        One for a world that has not arrived yet is kept until it does.
        """
        reward = np.asarray(reward, dtype=np.float64)
        with self._lock:
            if self.world is None or world_id != self.world_id:
                self._pending_truth = (world_id, reward)
                return None
            if reward.shape != (self.world.n_states,) or not np.all(np.isfinite(reward)):
                return "true reward has the wrong size or non-finite values"
            self.true_reward = reward
            self.true_reward_given = True
            self._evd_reference = None
            return None

    def _reject(self, reason: str) -> Rejection:
        """Count a refused demonstration under its reason's class (caller holds the lock)."""
        self.rejected[reason.split(":")[0]] += 1
        self.last_rejection = reason
        return Rejection(reason)

    def add(
        self, states: Any, actions: Any, proficiency: float, world_id: str | None = None,
        key: tuple[str, int] | None = None, demonstrator: str | None = None,
    ) -> Rejection | None:
        """Validate and fold in one demonstration; a Rejection says why it was refused.

        key (demonstrator id, sequence) names it: a valid one whose key was seen in this world
        is a duplicate, rejected and counted. demonstrator names who gave it where no key does
        (the pieces of one drive): estimate_proficiency groups by it.
        """
        if demonstrator is None and key is not None:
            demonstrator = key[0]
        with self._lock:
            if self.world is None or self.counts is None:
                return self._reject("no world: demonstration arrived before any world")
            if world_id is not None and world_id != self.world_id:
                return self._reject(
                    f"world mismatch: demonstration for {world_id[:64]!r}, learner has "
                    f"{self.world_id[:64]!r}"
                )
            try:
                proficiency = float(proficiency)
            except (TypeError, ValueError):
                return self._reject(f"bad proficiency: {str(proficiency)[:32]!r} is not a number")
            unlabelled = math.isnan(proficiency) and self.estimating
            if not unlabelled and (not math.isfinite(proficiency)
                                   or not -1.0 <= proficiency <= 1.0):
                return self._reject(
                    f"bad proficiency: {proficiency} is not a finite value in [-1, 1]"
                    + ("" if self.estimating else " (unlabelled demonstrations, NaN, need the "
                       "LIRL option estimate_proficiency)")
                )
            if not unlabelled:
                proficiency = self.quantise_proficiency(proficiency)
            if self.estimating:  # a group per demonstrator: bound their number
                who = demonstrator if demonstrator is not None else f"label {proficiency:g}"
                if (who not in self._demonstrators
                        and len(self._demonstrators) >= self.max_proficiency_groups):
                    return self._reject(
                        f"too many demonstrators: {who[:64]!r} would be number "
                        f"{len(self._demonstrators) + 1}, max_proficiency_groups is "
                        f"{self.max_proficiency_groups}"
                    )
            else:
                levels = self.counts.proficiencies
                if (len(levels) >= self.max_proficiency_groups
                        and not np.any(np.abs(levels - proficiency) < PROFICIENCY_RESOLUTION)):
                    return self._reject(
                        f"too many proficiency groups: {proficiency:g} would be group "
                        f"{len(levels) + 1}, max_proficiency_groups is "
                        f"{self.max_proficiency_groups}"
                    )
            states = np.asarray(states)
            actions = np.asarray(actions)
            if states.ndim != 1 or actions.ndim != 1 or len(states) != len(actions):
                return self._reject(
                    f"length mismatch: {states.size} states but {actions.size} actions"
                )
            if len(states) > self.max_demonstration_length:
                return self._reject(
                    f"too long: {len(states)} steps, max_demonstration_length is "
                    f"{self.max_demonstration_length}"
                )
            if states.dtype.kind not in "iu" or actions.dtype.kind not in "iu":
                return self._reject("bad indices: states and actions must be integers")
            demonstrator = demonstrator if self.estimating else None
            try:
                demo = (Demonstration.unlabelled(states, actions, demonstrator) if unlabelled
                        else Demonstration(states, actions, proficiency, demonstrator))
            except ValueError as error:
                return self._reject(f"bad indices: {error}")
            problem = validate_demonstration(demo, self.counts.n_states, self.counts.n_actions)
            if problem is not None:
                return self._reject(f"bad indices: {problem}")
            if key is not None and key in self._seen:
                return self._reject(f"duplicate: {key[0][:64]!r} #{key[1]} was received "
                                    "already")
            self.counts.add(demo)
            if self.estimating:
                self._demonstrators.add(demonstrator if demonstrator is not None
                                        else f"label {proficiency:g}")
            if key is not None:
                self._seen.add(key)
            self.accepted_since_fit += 1
            return None

    def _new_problem(self) -> None:
        """Another problem (world or reset): fits of the old one stop (caller holds the lock)."""
        self._problem += 1
        self._stop_fits.set()
        self._stop_fits = threading.Event()

    def cancel(self) -> None:
        """Stop a running fit now (shutdown); the learner stays usable."""
        with self._lock:
            self._stop_fits.set()
            self._stop_fits = threading.Event()

    def quantise_proficiency(self, proficiency: float) -> float:
        """A label on the proficiency grid (proficiency_resolution): nearby labels are one
        group, so the number of groups, and a refit's cost, is bounded."""
        steps = round(proficiency / self.proficiency_resolution)
        return float(min(1.0, max(-1.0, steps * self.proficiency_resolution)))

    def reset(self) -> int:
        """Forget every demonstration of the current world (the world stays); returns how
        many were forgotten."""
        with self._lock:
            if self.world is None or self.counts is None:
                return 0
            forgotten = self.counts.total
            self._forget_demonstrations()
            return forgotten

    def _forget_demonstrations(self) -> None:
        """A fresh problem in the current world: no demonstrations, fits or reward (its
        running fits stop); the caller holds the lock."""
        self._new_problem()
        mdp = self.world.mdp
        self.counts = DemonstrationCounts(mdp.n_states, mdp.n_actions, mdp.discount)
        self.last_fit = None
        self.last_cold_demonstrations = 0
        self.reward = None
        self.variance = None
        self.accepted_since_fit = 0
        self.history = []
        self._seen = SeenSequences()
        self._demonstrators = set()

    @property
    def rejected_total(self) -> int:
        return int(sum(self.rejected.values()))

    @property
    def n_demonstrations(self) -> int:
        return 0 if self.counts is None else self.counts.total

    @property
    def n_pending(self) -> int:
        """Demonstrations held until the first world arrives."""
        return len(self._pending)

    def fitted_state(self) -> dict[str, Any]:
        """World, reward, variance, last fit, history and counts taken together under the
        lock, so what is saved belongs to one refit (core.storage.save_learner)."""
        with self._lock:
            levels = (np.zeros(0), np.zeros(0, dtype=np.int64)) if self.counts is None else (
                self.counts.proficiencies, self.counts.n_demonstrations)
            return {"world": self.world, "world_id": self.world_id, "frame_id": self.frame_id,
                    "reward": self.reward, "variance": self.variance, "last_fit": self.last_fit,
                    "history": list(self.history), "proficiencies": levels[0],
                    "counts": np.asarray(levels[1]), "rejected": dict(self.rejected)}

    def proficiency_estimates(self) -> dict[str, dict[str, Any]]:
        """The last fit's estimated proficiency per demonstrator (given label, estimate, std,
        demonstrations), with estimate_proficiency; empty otherwise."""
        last = self.last_fit
        return dict(last.info.get("proficiency_estimates") or {}) if last is not None else {}

    def demonstrations_by_proficiency(self) -> tuple[np.ndarray, np.ndarray]:
        if self.counts is None:
            return np.zeros(0), np.zeros(0, dtype=np.int64)
        return self.counts.proficiencies, self.counts.n_demonstrations

    # ------------------------------------------------------------------ refit
    def count_due(self, every: int, early: bool = True) -> bool:
        """Whether the demonstrations accepted since the last fit call for a refit: `every`
        of them (0 = never), or with `early` the total reaching 1, 2, 4, ... up to `every`, so
        the first estimates come at once and the curve shows learning. The live learner and
        offline replay share this rule."""
        new, total = self.accepted_since_fit, self.n_demonstrations
        if new <= 0 or every <= 0:
            return False
        if every <= new:
            return True
        return early and total <= every and total & (total - 1) == 0

    def warm_start_allowed(self, n_demonstrations: int, last_cold: int) -> bool:
        """Whether a refit on n demonstrations may continue from the last fit, given the
        demonstrations of the last cold fit (see cold_refit_growth, cold_refits_until)."""
        growth, until = self.cold_refit_growth, self.cold_refits_until
        return (growth <= 0 or n_demonstrations < growth * max(last_cold, 1)
                or 0 < until <= last_cold)

    def snapshot(
        self,
    ) -> tuple[World, np.ndarray, DemonstrationCounts, FitResult | None, int, str,
               threading.Event]:
        """A consistent copy of what a refit needs (with the demonstrations of the last cold
        fit, the problem's token and the event that cancels its fits), so fitting runs outside
        the lock."""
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
                f"{self.world_id}#{self._problem}",
                self._stop_fits,
            )

    def refit(self) -> RefitReport:
        """Fit on everything accepted so far, warm-started from the last good fit."""
        started = time.perf_counter()
        try:
            world, features, counts, previous, last_cold, world_id, stop = self.snapshot()
        except RuntimeError as error:
            return RefitReport(False, str(error), 0, 0.0)
        try:
            with cancellable(stop):
                report = self._fit(world, features, counts, previous, last_cold, world_id,
                                   started)
        except FitCancelled:
            report = RefitReport(False, "fit cancelled (a new world, a reset or shutdown); "
                                 "kept the last reward", counts.total,
                                 time.perf_counter() - started)
        with self._lock:
            self.history.append(report)
        return report

    def _fit(
        self,
        world: World,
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
            if world_id != f"{self.world_id}#{self._problem}":
                return RefitReport(
                    False,
                    "world changed or demonstrations were reset during the fit; result "
                    "dropped",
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
            reference = EVDReference(world.mdp, truth, start=start_distribution(world))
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
