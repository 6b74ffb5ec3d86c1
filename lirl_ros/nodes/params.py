"""Declaring a node's parameters in one line each: described, ranged, read-only where asked.

    declare(self, "rate", 5.0, "demonstrations per second", low=0.001, high=1e4)

A range becomes the descriptor's integer_range or floating_point_range (by the default's
type), so rclpy itself refuses out-of-range values, at start-up and at runtime, with a reason.
A whole settings class (lirl_ros.core.config) is declared at once: ``declare_settings(node,
LearnerConfig)`` declares every field and returns the checked settings, and
``updated_settings`` checks a runtime change with the same rules.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from lirl_ros.core.config import Setting, Settings, Spec, declared, flat_settings

__all__ = ["INT32_MAX", "MAX_LENGTH", "MAX_RATE", "MIN_RATE", "declare",
           "declare_demonstrator", "declare_settings", "descriptor", "parameter_overrides",
           "updated_settings", "value"]

S = TypeVar("S", bound=Settings)

INT32_MAX = 2**31 - 1
#: What a demonstrator (or driver) may be asked for: items a second, steps an item.
MIN_RATE, MAX_RATE = 0.001, 10000.0
MAX_LENGTH = 10_000


def descriptor(
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    integer: bool = False,
    read_only: bool = False,
) -> ParameterDescriptor:
    """A ParameterDescriptor; with low and high, an inclusive range of the given kind."""
    result = ParameterDescriptor(description=description, read_only=read_only)
    if (low is None) != (high is None):
        raise ValueError("give both ends of a parameter range, or neither")
    if low is not None and high is not None:
        if integer:
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=1)]
        else:
            result.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
    return result


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    read_only: bool = False,
) -> Any:
    """Declare a parameter and return its value (an override or the default)."""
    integer = isinstance(default, int) and not isinstance(default, bool)
    node.declare_parameter(
        name, default,
        descriptor(description, low=low, high=high, integer=integer, read_only=read_only),
    )
    return value(node, name)


def declare_demonstrator(
    node: Node, default_proficiency: float, *, item: str, per: str, rate: float,
    length: int, min_length: int = 1, rate_meaning: str = "",
) -> None:
    """The parameters every demonstrator of a proficiency shares (objectworld demonstrators
    and map drivers): proficiency, rate, length, count, seed and id, in the words of its
    `item` ("demonstration", "drive") and of the world it restarts in (`per`); `rate_meaning`
    where its rate counts something else (a driver logging like a robot)."""
    declare(node, "proficiency", float(default_proficiency),
            "proficiency: 1 expert, -1 optimises the inverted reward, 0 random",
            low=-1.0, high=1.0)
    declare(node, "rate", rate, rate_meaning or f"{item}s per second", low=MIN_RATE,
            high=MAX_RATE)
    declare(node, "length", length, f"steps per {item}", low=min_length, high=MAX_LENGTH)
    declare(node, "count", 0, f"{item}s per {per}, then stop (0 = unlimited)",
            low=0, high=INT32_MAX)
    declare(node, "seed", 0, f"random seed (>= 0); the sequence restarts from it in every new "
            f"{per}", low=0, high=2**63 - 1)
    declare(node, "id", "", f"demonstrator_id of the {item}s ('' = node name)")


def value(node: Node, name: str) -> Any:
    """The current value of a declared parameter."""
    return node.get_parameter(name).value


def declare_settings(node: Node, cls: type[S], only: Collection[str] | None = None,
                     given: Mapping[str, Any] | None = None) -> S:
    """Declare every setting of `cls` (or those in `only`; the others take `given` or their
    defaults) as a parameter (its description, its range where rclpy can hold one, read-only
    unless live) and build the settings from the values: a refused value is a ValueError
    naming the parameter (a node's start-up error)."""
    values = dict(given or {})
    for name, item in flat_settings(cls):
        if only is not None and name not in only:
            continue
        what = declared(item)
        descriptor = setting_descriptor(what)
        # rclpy types an empty list as bytes: let an empty list of numbers take a real one
        descriptor.dynamic_typing = what.spec.kind == "floats" and not item.default
        node.declare_parameter(name, ros_value(item.default, what.spec), descriptor)
        values[name] = setting_value(value(node, name), what.spec)
    return cls.from_mapping(values)


def updated_settings(settings: S, parameters: Iterable[Parameter]) -> S:
    """`settings` with those of `parameters` that are its settings changed, checked as a new
    one is (ValueError with the reason); the same object when none is."""
    items = dict(flat_settings(type(settings)))
    changes = {p.name: setting_value(p.value, declared(items[p.name]).spec)
               for p in parameters if p.name in items}
    return settings.replace(**changes) if changes else settings


def parameter_overrides(settings: Settings) -> list[Parameter]:
    """Every setting as a parameter override (a node built in-process with these settings)."""
    items = dict(flat_settings(type(settings)))
    return [Parameter(name, value=ros_value(v, declared(items[name]).spec))
            for name, v in settings.flat().items()]


def setting_descriptor(what: Setting) -> ParameterDescriptor:
    """A setting's descriptor: its meaning, what it accepts, and rclpy's range check where the
    setting has a finite closed range of a scalar number."""
    spec = what.spec
    ranged = (spec.kind in ("int", "float") and not spec.nan and not spec.open_low
              and math.isfinite(spec.low) and math.isfinite(spec.high))
    result = descriptor(what.description, low=spec.low if ranged else None,
                        high=spec.high if ranged else None, integer=spec.kind == "int",
                        read_only=not what.live)
    result.additional_constraints = spec.describe()
    return result


def ros_value(setting: Any, spec: Spec) -> Any:
    """A setting's value as a parameter holds it: a list for a tuple, and [""] for an empty
    list of strings (rclpy cannot tell an empty list's type; setting_value drops "")."""
    if isinstance(setting, tuple):
        return list(setting) or ([""] if spec.kind == "strings" else [])
    return setting


def setting_value(parameter: Any, spec: Spec) -> Any:
    """A parameter's value as its setting takes it (lists of strings without empty ones)."""
    if spec.kind == "strings" and not isinstance(parameter, str):
        return tuple(str(v) for v in parameter if str(v))
    if spec.kind == "floats" and not isinstance(parameter, str):
        return tuple(float(v) for v in parameter)
    return parameter
