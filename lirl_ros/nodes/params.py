"""Declaring a node's parameters in one line each: described, ranged, read-only where asked.

    declare(self, "rate", 5.0, "demonstrations per second", low=0.001, high=1e4)

A range becomes the descriptor's integer_range or floating_point_range (by the default's
type), so rclpy itself refuses out-of-range values, at start-up and at runtime, with a reason.
"""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node

__all__ = ["INT32_MAX", "declare", "descriptor", "value"]

INT32_MAX = 2**31 - 1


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


def value(node: Node, name: str) -> Any:
    """The current value of a declared parameter."""
    return node.get_parameter(name).value
