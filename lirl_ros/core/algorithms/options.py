"""What each algorithm's options accept (type, range, choices), declared beside its fit and
checked where options are parsed (algorithms.validate_algorithm), so a bad value is refused up
front instead of failing every refit or running for ever."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from lirl_ros.core.config import Settings, Spec, declared, flat_settings

__all__ = [
    "OptionSpec",
    "choice",
    "flag",
    "number",
    "option_meanings",
    "option_specs",
    "settings_meanings",
    "settings_specs",
    "whole",
]


#: What one option accepts: the settings Spec (lirl_ros.core.config), one rule for both.
OptionSpec = Spec


def whole(low: float = -math.inf, high: float = math.inf, *, none: bool = False) -> OptionSpec:
    """A whole-number option in [low, high] (None too when `none`)."""
    return OptionSpec("int", low, high, none=none)


def number(low: float = -math.inf, high: float = math.inf, *, open_low: bool = False) -> OptionSpec:
    """A real option in [low, high], or (low, high] when `open_low`."""
    return OptionSpec("float", low, high, open_low=open_low)


def flag() -> OptionSpec:
    """A true-or-false option."""
    return OptionSpec("bool")


def choice(*choices: str) -> OptionSpec:
    """An option that is one of these words."""
    return OptionSpec("choice", choices=choices)


def option_specs(function: Callable[..., Any]) -> dict[str, OptionSpec]:
    """The OptionSpec of each option a registered fit declared (see irl_algorithm)."""
    return dict(getattr(function, "option_specs", {}))


def settings_specs(settings: type[Settings]) -> dict[str, OptionSpec]:
    """The OptionSpec of each setting of a settings class, by flat name: the options of a fit
    declared as typed groups (see irl_algorithm's `settings`)."""
    return {name: declared(item).spec for name, item in flat_settings(settings)}


def option_meanings(function: Callable[..., Any]) -> dict[str, str]:
    """What each option of a registered fit means, where it declared it (a settings field)."""
    return dict(getattr(function, "option_meanings", {}))


def settings_meanings(settings: type[Settings]) -> dict[str, str]:
    """The description of each setting of a settings class, by flat name."""
    return {name: declared(item).description for name, item in flat_settings(settings)}
