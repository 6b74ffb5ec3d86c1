"""What each algorithm's options accept (type, range, choices), declared beside its fit and
checked where options are parsed (algorithms.validate_algorithm), so a bad value is refused up
front instead of failing every refit or running for ever."""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["OptionSpec", "choice", "flag", "number", "option_specs", "whole"]


@dataclass(frozen=True)
class OptionSpec:
    """What one fit option accepts: a whole number or a real in a range, or one of some
    words; checked where options are parsed (algorithms.validate_algorithm), so a bad value
    is refused up front instead of failing every refit or running for ever."""

    kind: str  # "int", "float", "bool" or "choice"
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False  # low itself refused (a tolerance must be > 0)
    choices: tuple[str, ...] = ()
    none: bool = False  # None (JSON null) accepted, meaning "no limit"

    def describe(self) -> str:
        """The accepted values in words, for errors and docs/algorithms.md."""
        if self.kind == "choice":
            text = "one of " + ", ".join(self.choices)
        elif self.kind == "bool":
            text = "true or false"
        else:
            low = "" if self.low == -math.inf else f"{_text(self.low)} {'<' if self.open_low else '<='} "
            high = "" if self.high == math.inf else f" <= {_text(self.high)}"
            text = f"{low}{'whole number' if self.kind == 'int' else 'number'}{high}"
        return text + (" or null" if self.none else "")

    def check(self, algorithm: str, name: str, value: Any) -> Any:
        """The value (an int as a float where a real is asked), or ValueError saying why not."""
        if value is None and self.none:
            return None
        if self.kind == "choice":
            if isinstance(value, str) and value in self.choices:
                return value
        elif self.kind == "bool":
            if isinstance(value, bool):
                return value
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            pass
        elif self.kind == "int" and isinstance(value, numbers.Integral):
            if self._in_range(value):
                return int(value)
        elif self.kind == "float" and math.isfinite(value) and self._in_range(value):
            return float(value)
        raise ValueError(f"{algorithm} option {name} must be {self.describe()}, got {value!r}")

    def _in_range(self, value: float) -> bool:
        above = value > self.low if self.open_low else value >= self.low
        return above and value <= self.high


def _text(bound: float) -> str:
    """A range bound as written in docs: 100000, not 1e+05; 1e-06 stays short."""
    return str(int(bound)) if bound == int(bound) else f"{bound:g}"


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
