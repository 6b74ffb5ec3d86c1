"""What each algorithm's options accept and mean, read off the settings class its fit declares
(results.irl_algorithm's `settings`), so the registry checks a value (algorithms.validate_algorithm)
and the docs describe it from the one declaration, and a bad value is refused up front instead of
failing every refit or running for ever."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from lirl_ros.core.config import Settings, Spec, declared, flat_settings

__all__ = [
    "option_meanings",
    "option_specs",
    "settings_meanings",
    "settings_specs",
]


def option_specs(function: Callable[..., Any]) -> dict[str, Spec]:
    """What each option of a registered fit accepts, by name (see irl_algorithm)."""
    return dict(getattr(function, "option_specs", {}))


def settings_specs(settings: type[Settings]) -> dict[str, Spec]:
    """The Spec of each setting of a settings class, by flat name: a fit's options."""
    return {name: declared(item).spec for name, item in flat_settings(settings)}


def option_meanings(function: Callable[..., Any]) -> dict[str, str]:
    """What each option of a registered fit means, by name (its setting's description)."""
    return dict(getattr(function, "option_meanings", {}))


def settings_meanings(settings: type[Settings]) -> dict[str, str]:
    """The description of each setting of a settings class, by flat name."""
    return {name: declared(item).description for name, item in flat_settings(settings)}
