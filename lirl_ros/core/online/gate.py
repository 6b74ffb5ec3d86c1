"""Every input rule of the online learner: how messages are read, which world to learn in,
what waits for a world (held inputs, a map's missing layers), what a demonstration or drive must
be to be learned from, and the counters of what was refused.

The gate reads, judges and records; it never folds anything in (OnlineLearner does, with what
the gate accepted). A refused input is a Rejection whose reason is counted under its class (the
text before the first colon), never an exception: one count per refused message (a world, map
or layer that cannot be used too, as "unusable world", "unusable map", "unusable layer"), however
many pieces a refused drive was cut into. ``read`` runs outside the learner's lock (it
decodes arrays); everything else is called under it.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from lirl_ros.core.engine.demos import (
    PROFICIENCY_RESOLUTION,
    Demonstration,
    DemonstrationCounts,
    validate_demonstration,
)
from lirl_ros.core.io import messages
from lirl_ros.core.online.config import ALL_WORLDS, InputLimits
from lirl_ros.core.online.robot_log import ROBOT_LOG_KINDS
from lirl_ros.core.online.sequences import SeenSequences
from lirl_ros.core.online.state import Arrival, Rejection
from lirl_ros.core.worlds.mapinput import MapAssembler, MapSpec
from lirl_ros.core.worlds.world import World

__all__ = ["FILL_IN_FACTOR", "INPUT_KINDS", "MAX_PATH_PIECES", "MAX_PENDING",
           "MAX_PENDING_VALUES", "MAX_UNUSABLE_KEPT", "InputGate", "Read"]

#: What OnlineLearner.receive() takes: the message types of the learner's topics (a "layer",
#: "path" or "pose" names its topic in `source`, a "pose" its type in `msgtype`).
INPUT_KINDS = ("world", "true_reward", "demonstration", "map", "layer", "path",
               "path_demonstration", *ROBOT_LOG_KINDS)
#: Inputs held while no world has arrived; more are rejected ("no world").
MAX_PENDING = 10_000
#: And their size: held states, actions and path poses together (about 80 MB as int32 and
#: float64 pairs), so a few huge inputs cannot fill memory either.
MAX_PENDING_VALUES = 10_000_000
#: Why the latest unusable world inputs were refused, kept for the status and offline replay's
#: summary (each is also counted): a flood of bad worlds cannot fill memory.
MAX_UNUSABLE_KEPT = 100
#: The most demonstrations one path (a drive) may be cut into: one message cannot weigh as
#: thousands of demonstrations (its steps, all pieces together, are max_demonstration_length's).
MAX_PATH_PIECES = 100
#: A path whose steps, fill-in included, pass this many times max_demonstration_length is
#: refused from its positions, before any cell is filled in: twice, so a jump through a wall
#: (cut, not learned) does not refuse a path whose learned steps fit, and the fill-in built
#: stays a few megabytes at most.
FILL_IN_FACTOR = 2
#: What the map assembler says of a layer it keeps for a map of its geometry: not a refusal.
_KEPT = "kept until a map of its geometry"


class Read(NamedTuple):
    """A message as read: ``kind`` "world" (value a World, with its frame), "true_reward" (a
    ReceivedReward), "demonstration" (a ReceivedDemonstration), "drive" (path, proficiency,
    demonstrator id, key), "waiting" (a map still missing parts, with a note or None), or why
    it cannot be used: "unusable" (a world input: (what, problem)), "refused" (a demonstration
    or drive), "problem" (a truth)."""

    kind: str
    value: Any = None
    frame_id: str = ""


class InputGate:
    """Judges inputs against the limits, the world policy and what this world has seen."""

    def __init__(self, limits: InputLimits, world_policy: str, estimating: bool,
                 map_spec: MapSpec | None) -> None:
        self.limits = limits
        self.world_policy = world_policy
        #: LIRL learns each demonstrator's proficiency: groups by demonstrator id, NaN labels.
        self.estimating = estimating
        self.world_id = ""  # the world demonstrations must name
        self.rejected: Counter[str] = Counter()
        self.last_rejection = ""
        self.unusable_worlds: deque[str] = deque(maxlen=MAX_UNUSABLE_KEPT)
        self._counting = True  # False while a drive's pieces are judged: the drive counts once
        self.ignored_worlds: Counter[str] = Counter()
        self.path_cuts: Counter[str] = Counter()
        # Inputs before the first world, in order: ("demo", ReceivedDemonstration) or
        # ("path", (ReceivedPath, proficiency, demonstrator_id, key)), and their size.
        self._held: list[tuple[str, Any]] = []
        self._held_values = 0
        self._seen = SeenSequences()  # (demonstrator, sequence) pairs of this problem
        self._demonstrators: set[str] = set()  # with estimating: this problem's groups
        #: With a map spec the world comes from map and layer messages (a thread-safe
        #: assembler keeps the latest of each until they make a world).
        self._assembler = (None if map_spec is None
                           else MapAssembler(map_spec, limits.max_map_cells))

    # ------------------------------------------------------------------ messages
    def read(self, kind: str, msg: Any, source: str, proficiency: float) -> Read:
        """A message of `kind` (OnlineLearner.receive's) as core values, or why not."""
        if kind in ("map", "layer"):
            return self._grid(kind, msg, source)
        try:
            if kind == "world":
                world = messages.world_from_msg(msg, self.limits.max_world_size)
                frame_id = messages.text_field(
                    getattr(getattr(msg, "header", None), "frame_id", ""), "frame_id") or "map"
                return Read("world", world, frame_id)
            if kind == "true_reward":
                return Read("true_reward", messages.reward_from_msg(msg))
            if kind == "demonstration":
                return Read("demonstration", messages.demonstration_from_msg(msg))
            if kind == "path":
                return Read("drive", (messages.path_from_msg(msg), proficiency, source, None))
            if kind == "path_demonstration":
                path, proficiency, who, sequence = messages.path_demonstration_from_msg(msg)
                return Read("drive", (path, proficiency, who, (who, sequence)))
        except Exception as error:  # noqa: BLE001 - input never takes the learner down
            return self._unreadable(kind, msg, error)
        raise ValueError(f"unknown input kind {kind!r}")

    def _unreadable(self, kind: str, msg: Any, error: Exception) -> Read:
        if kind == "world" and isinstance(error, ValueError | TypeError | MemoryError):
            return Read("unusable", ("world",
                                     f"{str(getattr(msg, 'world_id', '?'))[:64]!r}: {error}"))
        if kind == "true_reward" and isinstance(error, ValueError | TypeError):
            return Read("problem", f"unusable true reward: {error}")
        if kind in ("world", "true_reward"):
            raise error
        return Read("refused", self.unreadable(kind, error))

    def no_input(self, read: Read) -> Arrival:
        """What a read that gave nothing to learn did: a refused demonstration or drive
        (counted), an unusable world input (recorded), a truth's problem, or a map waiting."""
        if read.kind == "refused":
            return Arrival(self.reject(read.value))
        if read.kind == "unusable":
            return Arrival(problem=self.unusable(*read.value))
        return Arrival(problem=read.value or "")

    @staticmethod
    def unreadable(kind: str, error: Exception) -> str:
        """The reason of a demonstration or drive that could not be read or judged."""
        what = "message" if kind == "demonstration" else "path"
        return f"unusable {what} ({type(error).__name__}): {error}"

    def _grid(self, kind: str, msg: Any, source: str) -> Read:
        """A map or a feature layer (nav_msgs/OccupancyGrid): with all of them, a MapWorld."""
        if self._assembler is None:
            what = "map" if kind == "map" else f"layer {source!r}"
            return Read("unusable", (kind, f"{what}: this learner takes no map (world_source "
                                     "objectworld)"))
        assembly = (self._assembler.map(msg) if kind == "map"
                    else self._assembler.layer(source, msg))
        if _KEPT in assembly.problem:
            return Read("waiting", assembly.problem)
        if assembly.problem:
            return Read("unusable", (kind, assembly.problem))
        if assembly.world is None:
            return Read("waiting")
        return Read("world", assembly.world, assembly.frame_id)

    # ------------------------------------------------------------------ records
    def reject(self, reason: str) -> Rejection:
        """Count a refused input under its reason's class (not yet for a drive's piece: its
        drive is counted once, in `pieces`)."""
        if self._counting:
            self.rejected[reason.split(":")[0]] += 1
        self.last_rejection = reason
        return Rejection(reason)

    def unusable(self, what: str, problem: str) -> str:
        """Count a world, map or layer message that could not be used as one refusal
        ("unusable map": ...) and keep why among the latest MAX_UNUSABLE_KEPT."""
        self.reject(f"unusable {what}: {problem}")
        self.unusable_worlds.append(problem)
        return problem

    def records(self) -> dict[str, Any]:
        """Copies of the counters, by LearnerState's field names."""
        return {"n_pending": len(self._held), "rejected": dict(self.rejected),
                "last_rejection": self.last_rejection,
                "unusable_worlds": tuple(self.unusable_worlds),
                "ignored_worlds": dict(self.ignored_worlds), "path_cuts": dict(self.path_cuts)}

    # ------------------------------------------------------------------ worlds
    def admits(self, world_id: str, have_world: bool) -> bool:
        """Whether world_policy lets this world in ("latest" and "all": any, "first": only
        while there is none, or the one named); a skipped one is counted."""
        policy = self.world_policy
        if (policy in ("latest", ALL_WORLDS) or (policy == "first" and not have_world)
                or world_id == policy):
            return True
        self.ignored_worlds[world_id[:64]] += 1
        return False

    def enter(self, world_id: str, *, joined: bool = False) -> list[tuple[str, Any]]:
        """A new world: a fresh problem (`joined`: the same problem, world_policy all), and the
        inputs held for it, in their order."""
        self.world_id = world_id
        if not joined:
            self.path_cuts = Counter()
            self.forget()
        held, self._held, self._held_values = self._held, [], 0
        return held

    def forget(self) -> None:
        """A fresh problem in the same world: no duplicates and no demonstrators seen yet."""
        self._seen = SeenSequences()
        self._demonstrators = set()

    def hold(self, kind: str, item: Any, values: int) -> Arrival:
        """Keep an input of `values` numbers that came before any world (held), within
        MAX_PENDING inputs and MAX_PENDING_VALUES numbers (else refused)."""
        if len(self._held) >= MAX_PENDING:
            return Arrival(self.reject(f"no world: input arrived before any world and "
                                       f"{MAX_PENDING} are held already"))
        if self._held_values + values > MAX_PENDING_VALUES:
            return Arrival(self.reject(
                f"no world: input arrived before any world and holding its {values} values "
                f"would pass the {MAX_PENDING_VALUES} held values allowed"))
        self._held.append((kind, item))
        self._held_values += values
        return Arrival(held=True)

    # ------------------------------------------------------------------ drives
    def drive(self, received: messages.ReceivedPath, key: tuple[str, int] | None, world: World,
              frame_id: str) -> Rejection | None:
        """Why a drive cannot be cut on this world, or None. A PathDemonstration's key enters
        the duplicate record here, whatever its pieces' fate."""
        if key is not None:
            if key in self._seen:
                return self._duplicate(key)
            self._seen.add(key)
        if getattr(world, "path_to_demonstrations", None) is None:
            return self.reject("no map: paths are learned on a map world only")
        if received.frame_id != frame_id:
            return self.reject(f"frame mismatch: path in {received.frame_id!r}, the map in "
                               f"{frame_id!r}")
        if received.xy.shape[0] == 0:
            return self.reject("empty path: no poses")
        return None

    def cut(self, world: Any, xy: np.ndarray, min_steps: int) -> Any:
        """A drive's positions cut into pieces on a map world, its fill-in bounded first
        (FILL_IN_FACTOR): the cells between far poses are never built for a refused path."""
        most = FILL_IN_FACTOR * self.limits.max_demonstration_length
        return world.path_to_demonstrations(xy, min_steps=min_steps, max_steps=most)

    def pieces(self, conversion: Any, min_steps: int, same_world: bool,
               accept: Callable[[np.ndarray, np.ndarray], Rejection | None],
               held_out: Callable[[list], bool]) -> Arrival:
        """The demonstrations a drive was cut into (its cuts counted), all to `held_out` (True:
        kept out of learning, nothing more done) or each through `accept` (judged and folded
        in). The drive is one message: refused pieces count once, under the last one's reason,
        so a bad label does not count once per piece."""
        if not same_world:
            return Arrival(self.reject("world mismatch: a new world came while the drive was "
                                       "cut"))
        problem = self.weight_problem(conversion)
        if problem is not None:
            return Arrival(self.reject(problem))
        if held_out(conversion.demonstrations):
            return Arrival()
        self.path_cuts.update(conversion.cuts)
        if not conversion.demonstrations:
            reasons = ", ".join(f"{n} {r}" for r, n in sorted(conversion.cuts.items()))
            return Arrival(self.reject(f"path unusable: no piece of {min_steps} steps "
                                       f"({reasons or 'nothing left'})"))
        self._counting = False
        try:
            refused = [r for s, a in conversion.demonstrations if (r := accept(s, a)) is not None]
        finally:
            self._counting = True
        if not refused:
            return Arrival()
        return Arrival(self.reject(refused[-1].reason))

    def weight_problem(self, conversion: Any) -> str | None:
        """Why a cut path weighs too much, or None: its pieces' steps together within
        max_demonstration_length, and at most MAX_PATH_PIECES pieces."""
        most = self.limits.max_demonstration_length
        if conversion.too_long:
            return (f"too long: path of {conversion.too_long} steps with its fill-in, more "
                    f"than {FILL_IN_FACTOR} x max_demonstration_length ({most})")
        pieces = conversion.demonstrations
        steps = sum(len(states) for states, _ in pieces)
        if steps > most:
            return (f"too long: path of {steps} steps in {len(pieces)} pieces, "
                    f"max_demonstration_length is {most} (for its pieces together)")
        if len(pieces) > MAX_PATH_PIECES:
            return f"too many pieces: path cut into {len(pieces)} pieces, at most {MAX_PATH_PIECES}"
        return None

    # ------------------------------------------------------------------ demonstrations
    def quantise(self, proficiency: float) -> float:
        """A label on the proficiency grid (proficiency_resolution): nearby labels are one
        group, so the number of groups, and a refit's cost, is bounded."""
        resolution = self.limits.proficiency_resolution
        steps = round(proficiency / resolution)
        return float(min(1.0, max(-1.0, steps * resolution)))

    def judge(
        self, states: Any, actions: Any, proficiency: Any, world_id: str | None,
        key: tuple[str, int] | None, demonstrator: str | None, counts: DemonstrationCounts,
        goal: int | None = None, levels: np.ndarray | None = None,
    ) -> Demonstration | Rejection:
        """The Demonstration to fold into `counts`, or why not. key (demonstrator id,
        sequence) names it: one seen in this problem is a duplicate. demonstrator names who
        gave it where no key does (a drive's pieces): estimate_proficiency groups by it. goal:
        where it was going (a drive's piece: END_GOAL, where it ends; None: no goal). levels:
        the problem's proficiency groups where they are not `counts`' (several worlds)."""
        if demonstrator is None and key is not None:
            demonstrator = key[0]
        if world_id is not None and world_id != self.world_id:
            return self.reject(f"world mismatch: demonstration for {world_id[:64]!r}, learner "
                               f"has {self.world_id[:64]!r}")
        try:
            proficiency = float(proficiency)
        except (TypeError, ValueError):
            return self.reject(f"bad proficiency: {str(proficiency)[:32]!r} is not a number")
        unlabelled = math.isnan(proficiency) and self.estimating
        if not unlabelled and (not math.isfinite(proficiency) or not -1.0 <= proficiency <= 1.0):
            return self.reject(
                f"bad proficiency: {proficiency} is not a finite value in [-1, 1]"
                + ("" if self.estimating else " (unlabelled demonstrations, NaN, need the "
                   "LIRL option estimate_proficiency)"))
        if not unlabelled:
            proficiency = self.quantise(proficiency)
        who = demonstrator if demonstrator is not None else f"label {proficiency:g}"
        refused = self._group_refusal(proficiency, who,
                                      counts.proficiencies if levels is None else levels)
        if refused is not None:
            return refused
        states, actions = np.asarray(states), np.asarray(actions)
        refused = self._shape_refusal(states, actions)
        if refused is not None:
            return refused
        demonstrator = demonstrator if self.estimating else None
        try:
            demo = (Demonstration.unlabelled(states, actions, demonstrator, goal) if unlabelled
                    else Demonstration(states, actions, proficiency, demonstrator, goal))
        except ValueError as error:
            return self.reject(f"bad indices: {error}")
        problem = validate_demonstration(demo, counts.n_states, counts.n_actions)
        if problem is not None:
            return self.reject(f"bad indices: {problem}")
        if key is not None and key in self._seen:
            return self._duplicate(key)
        if self.estimating:
            self._demonstrators.add(who)
        if key is not None:
            self._seen.add(key)
        return demo

    def _group_refusal(self, proficiency: float, who: str, levels: np.ndarray) -> Rejection | None:
        """At most max_proficiency_groups groups: demonstrators with estimate_proficiency,
        proficiency levels otherwise."""
        most = self.limits.max_proficiency_groups
        if self.estimating:
            if who not in self._demonstrators and len(self._demonstrators) >= most:
                return self.reject(f"too many demonstrators: {who[:64]!r} would be number "
                                   f"{len(self._demonstrators) + 1}, max_proficiency_groups is "
                                   f"{most}")
        elif (len(levels) >= most
              and not np.any(np.abs(levels - proficiency) < PROFICIENCY_RESOLUTION)):
            return self.reject(f"too many proficiency groups: {proficiency:g} would be group "
                               f"{len(levels) + 1}, max_proficiency_groups is {most}")
        return None

    def _shape_refusal(self, states: np.ndarray, actions: np.ndarray) -> Rejection | None:
        if states.ndim != 1 or actions.ndim != 1 or len(states) != len(actions):
            return self.reject(f"length mismatch: {states.size} states but {actions.size} "
                               "actions")
        if len(states) > self.limits.max_demonstration_length:
            return self.reject(f"too long: {len(states)} steps, max_demonstration_length is "
                               f"{self.limits.max_demonstration_length}")
        if states.dtype.kind not in "iu" or actions.dtype.kind not in "iu":
            return self.reject("bad indices: states and actions must be integers")
        return None

    def _duplicate(self, key: tuple[str, int]) -> Rejection:
        return self.reject(f"duplicate: {key[0][:64]!r} #{key[1]} was received already")
