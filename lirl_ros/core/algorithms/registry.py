"""The algorithm registry: user-facing names to fit functions, and the one check of options.

Every algorithm is a module exposing ``fit(mdp, features, counts, *, seed=0, init=None,
**options) -> FitResult`` (``results.irl_algorithm`` gives it that signature); this registry
maps user-facing names (``lirl fit --algorithm``, the learner's ``algorithm`` parameter,
``lirl bench table2``) to them, imported lazily. Nothing imports this module back.
"""

from __future__ import annotations

import importlib
import inspect
import json
from collections.abc import Iterable
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.options import option_meanings, option_specs
from lirl_ros.core.algorithms.results import (
    INPUT_NAMES,
    FitFunction,
    FitInputs,
    FitResult,
    free_reward_of,
)
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.mdp import MDP

__all__ = [
    "ALGORITHMS",
    "check_options",
    "fit",
    "fit_inputs",
    "get_algorithm",
    "options_table",
    "parse_options",
    "takes_option",
    "validate_algorithm",
]


#: name -> (module, function). GPIRL is LIRL restricted to positive demonstrations.
ALGORITHMS: dict[str, tuple[str, str]] = {
    "lirl": ("lirl_ros.core.algorithms.lirl", "fit"),
    "gpirl": ("lirl_ros.core.algorithms.lirl", "fit_gpirl"),
    "maxent": ("lirl_ros.core.algorithms.maxent", "fit"),
    "al": ("lirl_ros.core.algorithms.al", "fit"),
    "sal": ("lirl_ros.core.algorithms.al", "fit_supervised"),
    "mmp": ("lirl_ros.core.algorithms.mmp", "fit"),
    "smmp": ("lirl_ros.core.algorithms.mmp", "fit_supervised"),
    "birl": ("lirl_ros.core.algorithms.birl", "fit"),
    "bnpfirl": ("lirl_ros.core.algorithms.bnpfirl", "fit"),
}


def get_algorithm(name: str) -> FitFunction:
    """The fit function of an algorithm by name, with a clear error for unknown names."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; choose from {', '.join(ALGORITHMS)}")
    module, function = ALGORITHMS[name]
    try:
        return getattr(importlib.import_module(module), function)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"algorithm {name!r} is not available: {error}") from error


def fit(
    name: str,
    mdp: MDP,
    features: np.ndarray,
    counts: DemonstrationCounts,
    **options: Any,
) -> FitResult:
    """Fit the named algorithm; every entry point (CLI, learner, bench) goes through here.

    seed and init are the fit's inputs; the other options are checked first
    (validate_algorithm): a misspelt one is a ValueError, not ignored.
    """
    inputs = {key: options.pop(key) for key in list(options) if key in INPUT_NAMES}
    checked = validate_algorithm(name, options)
    result = get_algorithm(name)(mdp, features, counts, **inputs, **checked)
    result.free_reward = free_reward_of(result.reward, counts.good_departures)
    return result


def validate_algorithm(name: str, options: dict[str, Any]) -> dict[str, Any]:
    """The options of a fit of `name` (a copy, values as the fit takes them), after checking
    both: the one place a name and its options are validated (ValueError naming an unknown
    algorithm or option, or a value of the wrong type or out of range, before any fit runs)."""
    function = get_algorithm(name)
    parameters = _option_parameters(function)
    unknown = sorted(set(options) - set(parameters))
    if unknown:
        raise ValueError(
            f"{name} has no option {', '.join(map(repr, unknown))}; "
            f"its options: {', '.join(sorted(parameters))}"
        )
    specs = option_specs(function)
    checked = {key: specs[key].check(f"{name} option", key, value)
               for key, value in options.items()}
    check = getattr(function, "option_check", None)
    if check is not None:
        check(_with_defaults(function, checked))
    return checked


def fit_inputs(name: str, options: dict[str, Any]) -> FitInputs:
    """What a fit of `name` with these options needs of its demonstrations (unlabelled ones,
    demonstrator ids), as its algorithm declares it; the options are validated first."""
    checked = validate_algorithm(name, options)
    function = get_algorithm(name)
    declared = getattr(function, "fit_inputs", None)
    return FitInputs() if declared is None else declared(_with_defaults(function, checked))


def _option_parameters(function: FitFunction) -> dict[str, inspect.Parameter]:
    """A fit's options by name: its signature without the inputs (seed, init, ...)."""
    return {
        p.name: p
        for p in inspect.signature(function).parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in INPUT_NAMES
    }


def _with_defaults(function: FitFunction, checked: dict[str, Any]) -> dict[str, Any]:
    """Every option of a fit: its defaults, then the checked values given."""
    defaults = {key: p.default for key, p in _option_parameters(function).items()}
    return {**defaults, **checked}


def takes_option(name: str, option: str) -> bool:
    """Whether the named algorithm has this option."""
    return option in _option_parameters(get_algorithm(name))


def check_options(name: str, options: dict[str, Any]) -> None:
    """ValueError naming an unknown algorithm or any option it does not take (validate_algorithm)."""
    validate_algorithm(name, options)


def parse_options(pairs: str | Iterable[str], algorithm: str | None = None) -> dict[str, Any]:
    """KEY=VALUE pairs (a list, or one string split on spaces and commas) to fit options.

    Values are JSON where they parse (3, 1e-6, true, "single") and strings otherwise, so
    ``scheme=single restarts=3`` gives {"scheme": "single", "restarts": 3}. Every user-facing
    entry point (``lirl fit --option``, the learner's ``options`` parameter, ``lirl replay``,
    ``lirl bench table2``) reads options through here. With `algorithm`, keys it does not
    take and values out of their range are an error (validate_algorithm).
    """
    items = pairs.replace(",", " ").split() if isinstance(pairs, str) else list(pairs)
    options: dict[str, Any] = {}
    for pair in items:
        key, sep, text = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"options are KEY=VALUE pairs, got {pair!r}")
        try:
            options[key] = json.loads(text)
        except json.JSONDecodeError:
            options[key] = text
    if algorithm is not None:
        options = validate_algorithm(algorithm, options)
    return options


def options_table() -> str:
    """The Markdown table of every algorithm's options (docs/algorithms.md, 'Options and their
    values'): default as ``--option`` takes it, the values it accepts and what it means, from
    each fit's settings."""
    rows = ["| algorithm | option | default | values | meaning |", "|---|---|---|---|---|"]
    for name in ALGORITHMS:
        function = get_algorithm(name)
        specs = option_specs(function)
        meanings = option_meanings(function)
        for key, parameter in _option_parameters(function).items():
            rows.append(f"| `{name}` | `{key}` | {_option_text(parameter.default)} | "
                        f"{specs[key].describe()} | {meanings[key]} |")
    return "\n".join(rows) + "\n"


def _option_text(value: Any) -> str:
    """A value as ``--option KEY=VALUE`` writes it: the inverse of parse_options (JSON, or the
    bare word for a string)."""
    return value if isinstance(value, str) else json.dumps(value)
