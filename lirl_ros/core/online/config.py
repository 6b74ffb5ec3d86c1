"""What an online learner is run with, declared once: the learner node's parameters, the flags
of `lirl replay --offline` and `lirl session`, and the docs table are all built from these
fields, and a bad value is refused here, once, whichever way it came in.

A live run and its offline replay given the same LearnerConfig learn the same reward (where the
live refits happened at the same counts: see RefitPolicy.refit_period).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from lirl_ros.core.config import INT32_MAX, Settings, group, setting
from lirl_ros.core.robotlog.drives import DriveRules
from lirl_ros.core.worlds.limits import (
    MAX_LEARNER_MAP_CELLS,
    MAX_OBJECTWORLD_SIDE,
    MAX_UNION_WORLDS,
)
from lirl_ros.core.worlds.mapinput import MapSpec

__all__ = ["ALL_WORLDS", "SELECTION_RULES", "WORLD_SOURCES", "InputLimits", "LearnerConfig", "RefitPolicy", "Validation",
           "learner_config", "options_text"]

#: Where the world comes from: ObjectWorld messages, or a map with its layers (and drives).
WORLD_SOURCES = ("objectworld", "map")
#: What picks the fit a refit publishes: the optimiser's end, or held-out demonstrations.
SELECTION_RULES = ("objective", "held_out")
#: The world_policy that keeps every world and learns across them (core.online.kept); a world
#: literally named "all" cannot be picked by name.
ALL_WORLDS = "all"
#: The largest seed a ROS integer parameter holds.
INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class InputLimits(Settings):
    """What a careless or hostile sender cannot make the learner build or weigh
    (docs/architecture.md, "Input limits", says why each is what it is)."""

    max_world_size: int = setting(MAX_OBJECTWORLD_SIDE, "largest objectworld side built",
                                  low=2, high=INT32_MAX)
    max_map_cells: int = setting(MAX_LEARNER_MAP_CELLS, "largest map (cells) built", low=1,
                                 high=INT32_MAX)
    max_demonstration_length: int = setting(10_000, "longer demonstrations are rejected (steps)",
                                            low=1, high=INT32_MAX)
    proficiency_resolution: float = setting(0.01, "proficiency labels are rounded to this grid",
                                            low=1e-6, high=1.0)
    max_proficiency_groups: int = setting(16, "most proficiency groups per world (one solve "
                                          "each per evaluation)", low=1, high=201)


@dataclass(frozen=True)
class RefitPolicy(Settings):
    """When a refit runs and how it starts (core.online.refit applies it)."""

    refit_period: float = setting(
        2.0, "seconds between refits while new demonstrations arrive (0 = off; offline replay "
        "measures them on the bag's clock)", low=0.0, high=1e6, live=True)
    refit_every_n: int = setting(16, "refit after this many new demonstrations (0 = off)",
                                 low=0, high=INT32_MAX, live=True, flag="--refit-every")
    early_refits: bool = setting(True, "also refit at 1, 2, 4, ... demonstrations up to "
                                 "refit_every_n, so the first estimates come at once", live=True)
    cold_refit_growth: float = setting(
        2.0, "refit cold (the first fit's restarts, no warm start) whenever the demonstrations "
        "grew by this factor since the last cold fit (0 = never)", low=0.0, high=1e6, live=True)
    cold_refits_until: int = setting(
        16, "no cold refit once this many demonstrations were fitted cold, so the estimate "
        "follows one posterior mode (0 = no limit)", low=0, high=INT32_MAX, live=True)
    min_demonstrations: int = setting(1, "no fit before this many accepted demonstrations",
                                      low=1, high=INT32_MAX, live=True)
    warm_start: bool = setting(True, "start each refit from the last")
    coarse_start: float = setting(
        0.0, "a cold refit of goal-directed drives on a map first learns them on learning "
        "cells of about this size (metres) and starts from that model: faster, routes no "
        "better (docs/maps.md, 'Coarse starts'; 0 = off; no effect where the world's cells "
        "are over half this size)", low=0.0, high=1e3, live=True)
    coarse_refine: int = setting(
        0, "after a coarse start, at most this many L-BFGS iterations on the map's own cells "
        "(0: the algorithm's own limit); bounds a native-resolution fit's time (docs/maps.md, "
        "'Coarse starts')", low=0, high=100_000, live=True)


@dataclass(frozen=True)
class Validation(Settings):
    """How a learned cost map is judged without a true reward (core.worlds.validation)."""

    holdout: float = setting(
        0.0, "share of drives and demonstrations held out of learning to judge the reward by "
        "(their likelihood; on a map, routes planned between their ends; 0: none); drawn per "
        "drive from the seed", low=0.0, high=0.9)
    select: str = setting(
        "objective", "which fit a refit publishes: 'objective' (where the optimiser ends) or "
        "'held_out' (a warm and a cold fit, the one under which the held-out demonstrations "
        "are likelier; needs holdout > 0)", choices=SELECTION_RULES)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.select == "held_out" and self.holdout <= 0.0:
            raise ValueError("select=held_out needs holdout > 0: nothing held out would judge "
                             "the fits")


@dataclass(frozen=True)
class LearnerConfig(Settings):
    """Everything an OnlineLearner is run with; flat names are the learner node's parameters.

    ``options`` is the algorithm's KEY=VALUE text (a mapping is accepted and written as that
    text); ``fit_options`` holds it parsed and checked against the algorithm."""

    algorithm: str = setting("lirl", "IRL algorithm (a registry name: lirl, gpirl, maxent, ...)",
                             nonempty=True)
    options: str = setting("", "algorithm options, KEY=VALUE pairs, e.g. 'scheme=single "
                           "max_inducing=256'", flag="--option")
    seed: int = setting(0, "random seed of the fits", low=0, high=INT64_MAX)
    world_source: str = setting("objectworld", "where the world comes from: ObjectWorld "
                                "messages, or a map with its feature layers and drives",
                                choices=WORLD_SOURCES, flag="--world")
    world_policy: str = setting("latest", "which world to learn in: 'latest' (a new world id is "
                                "a new problem), 'first' (keep the first world), 'all' (keep "
                                f"every world, up to {MAX_UNION_WORLDS}, and learn across them) "
                                "or a world id (not one named 'all')", nonempty=True)
    limits: InputLimits = group(InputLimits)
    refit: RefitPolicy = group(RefitPolicy)
    map: MapSpec = group(MapSpec)
    drives: DriveRules = group(DriveRules)
    validation: Validation = group(Validation)
    fit_options: Mapping[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from lirl_ros.core.algorithms.registry import parse_options

        if isinstance(self.options, Mapping):
            object.__setattr__(self, "options", options_text(self.options))
        super().__post_init__()
        # ValueError for an unknown algorithm or an option it does not take or refuses.
        parsed = parse_options(self.options, self.algorithm)
        object.__setattr__(self, "fit_options", MappingProxyType(parsed))

    @property
    def is_map(self) -> bool:
        return self.world_source == "map"


def options_text(options: Mapping[str, Any]) -> str:
    """Fit options as the KEY=VALUE text the `options` setting holds, which parse_options
    reads back to the same values: a word as it is (scheme=single), anything else as JSON."""
    return " ".join(f"{key}={_option_value(value)}" for key, value in options.items())


def _option_value(value: Any) -> str:
    if isinstance(value, str) and value and not any(c in value for c in " ,\"'"):
        try:
            json.loads(value)
        except json.JSONDecodeError:
            return value  # parse_options keeps text that is not JSON as text
    return json.dumps(value)


def learner_config(**flat: Any) -> LearnerConfig:
    """A LearnerConfig from flat names (``learner_config(algorithm="maxent",
    max_proficiency_groups=4)``); an unknown name or a bad value is a ValueError."""
    return LearnerConfig.from_mapping(flat)
