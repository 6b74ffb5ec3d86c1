"""Declaring a node's parameters in one line each: described, ranged, read-only where asked.

    declare(self, "rate", 5.0, "demonstrations per second", low=0.001, high=1e4)

A range becomes the descriptor's integer_range or floating_point_range (by the default's
type), so rclpy itself refuses out-of-range values, at start-up and at runtime, with a reason.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

__all__ = ["INT32_MAX", "MAX_LENGTH", "MAX_RATE", "MIN_RATE", "declare",
           "declare_demonstrator", "descriptor", "value"]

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
    length: int, min_length: int = 1,
) -> None:
    """The parameters every demonstrator of a proficiency shares (objectworld demonstrators
    and map drivers): proficiency, rate, length, count, seed and id, in the words of its
    `item` ("demonstration", "drive") and of the world it restarts in (`per`)."""
    declare(node, "proficiency", float(default_proficiency),
            "proficiency: 1 expert, -1 optimises the inverted reward, 0 random",
            low=-1.0, high=1.0)
    declare(node, "rate", rate, f"{item}s per second", low=MIN_RATE, high=MAX_RATE)
    declare(node, "length", length, f"steps per {item}", low=min_length, high=MAX_LENGTH)
    declare(node, "count", 0, f"{item}s per {per}, then stop (0 = unlimited)",
            low=0, high=INT32_MAX)
    declare(node, "seed", 0, f"random seed (>= 0); the sequence restarts from it in every new "
            f"{per}", low=0, high=2**63 - 1)
    declare(node, "id", "", f"demonstrator_id of the {item}s ('' = node name)")


def value(node: Node, name: str) -> Any:
    """The current value of a declared parameter."""
    return node.get_parameter(name).value
