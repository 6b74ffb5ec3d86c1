"""Typed settings: frozen dataclasses whose fields carry their default, range and description.

One declaration serves every surface that shows a setting, so a setting exists once: the
dataclass checks its values once (``__post_init__``), the learner node declares its parameters
from the fields (nodes.params.declare_settings), the command line builds its flags from them
(``add_setting_flags``, read back with ``settings_from_args``), and the docs tables are
generated from them (``settings_table``). An algorithm option is the same thing: ``Spec`` is
what a value may be.

    @dataclass(frozen=True)
    class RefitPolicy(Settings):
        refit_every_n: int = setting(16, "refit after this many new demonstrations (0 = off)",
                                     low=0, high=INT32_MAX)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

__all__ = [
    "INT32_MAX",
    "Setting",
    "Settings",
    "Spec",
    "add_setting_flags",
    "declared",
    "flag_of",
    "flat_settings",
    "group",
    "setting",
    "settings_from_args",
    "settings_table",
]

#: The largest whole number a ROS integer parameter range may name.
INT32_MAX = 2**31 - 1
#: Where a field's Setting lives in its dataclass metadata.
_KEY = "lirl_setting"
#: Kinds a Spec knows; "strings" and "floats" are lists (ROS string[] and double[]).
KINDS = ("int", "float", "bool", "choice", "str", "strings", "floats")


@dataclass(frozen=True)
class Spec:
    """What one value accepts: a whole number or a real in a range, a flag, one of some words,
    a string, or a list of strings or reals (each real in the range)."""

    kind: str
    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False  # low itself refused (a tolerance must be > 0)
    choices: tuple[str, ...] = ()
    none: bool = False  # None (JSON null) accepted, meaning "no limit"
    nonempty: bool = False  # a string (or list) that may not be empty
    nan: bool = False  # NaN accepted besides the range (a real meaning "any" or "unset")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown setting kind {self.kind!r}; one of {', '.join(KINDS)}")

    def describe(self) -> str:
        """The accepted values in words, for errors and the docs tables."""
        if self.kind == "choice":
            text = "one of " + ", ".join(self.choices)
        elif self.kind == "bool":
            text = "true or false"
        elif self.kind == "str":
            text = "a non-empty string" if self.nonempty else "a string"
        elif self.kind == "strings":
            text = "a list of strings"
        else:
            low = "" if self.low == -math.inf else f"{_text(self.low)} {'<' if self.open_low else '<='} "
            high = "" if self.high == math.inf else f" <= {_text(self.high)}"
            noun = {"int": "whole number", "float": "number", "floats": "each number"}[self.kind]
            text = f"{low}{noun}{high}"
            if self.kind == "floats":
                text = f"a list of numbers ({text})" if text != noun else "a list of numbers"
        return text + (" or null" if self.none else "") + (" or NaN" if self.nan else "")

    def check(self, owner: str, name: str, value: Any) -> Any:
        """The value as the setting keeps it (an int as a float where a real is asked, a list as
        a tuple), or ValueError naming `owner` and `name` and what they accept."""
        if value is None and self.none:
            return None
        checked = self._checked(value)
        if checked is _REFUSED:
            owner = f"{owner} " if owner else ""
            raise ValueError(f"{owner}{name} must be {self.describe()}, got {value!r}")
        return checked

    def _checked(self, value: Any) -> Any:
        if self.kind == "choice":
            return value if isinstance(value, str) and value in self.choices else _REFUSED
        if self.kind == "bool":
            return value if isinstance(value, bool) else _REFUSED
        if self.kind == "str":
            return value if isinstance(value, str) and (value or not self.nonempty) else _REFUSED
        if self.kind in ("strings", "floats"):
            if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
                return _REFUSED
            items = tuple(value)
            element = Spec("str" if self.kind == "strings" else "float", self.low, self.high,
                           self.open_low)
            checked = tuple(element._checked(item) for item in items)
            if any(item is _REFUSED for item in checked) or (self.nonempty and not checked):
                return _REFUSED
            return checked
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return _REFUSED
        if self.kind == "int":
            return int(value) if isinstance(value, numbers.Integral) and self._in_range(value) else _REFUSED
        if self.nan and math.isnan(value):
            return float(value)
        return float(value) if math.isfinite(value) and self._in_range(value) else _REFUSED

    def _in_range(self, value: float) -> bool:
        above = value > self.low if self.open_low else value >= self.low
        return above and value <= self.high


_REFUSED = object()  # what _checked returns for a value the Spec does not accept


def _text(bound: float) -> str:
    """A range bound as written in docs: 100000, not 1e+05; 1e-06 stays short."""
    return str(int(bound)) if bound == int(bound) else f"{bound:g}"


@dataclass(frozen=True)
class Setting:
    """One field's declaration: what it accepts, what it means, and how surfaces show it."""

    spec: Spec
    description: str
    #: May change while a node runs (a ROS parameter that is not read-only).
    live: bool = False
    #: The command-line flag when it is not the name with dashes (``--refit-every``).
    flag: str | None = None


def _kind(default: Any, choices: tuple[str, ...]) -> str:
    if choices:
        return "choice"
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, tuple) and all(isinstance(v, str) for v in default) and default:
        return "strings"
    if isinstance(default, tuple):
        return "floats"
    raise TypeError(f"no setting kind for a default of type {type(default).__name__}")


def setting(
    default: Any,
    description: str,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    open_low: bool = False,
    choices: tuple[str, ...] = (),
    none: bool = False,
    nonempty: bool = False,
    nan: bool = False,
    kind: str | None = None,
    live: bool = False,
    flag: str | None = None,
) -> Any:
    """A dataclass field with its default and its Setting (the kind follows the default:
    give `kind` for an empty list or a None default)."""
    spec = Spec(kind or _kind(default, choices), low, high, open_low, choices, none, nonempty,
                nan)
    return dataclasses.field(default=default,
                             metadata={_KEY: Setting(spec, description, live, flag)})


def group(factory: type[Settings]) -> Any:
    """A field holding a nested group of settings (its fields flatten into the owner's flat
    names, see flat_settings)."""
    return dataclasses.field(default_factory=factory)


@dataclass(frozen=True)
class Settings:
    """Base of a frozen settings dataclass: every value checked once, on construction."""

    #: How errors name the owner ("" = the field name alone, as a ROS parameter reads).
    OWNER: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for item in dataclasses.fields(self):
            declared = item.metadata.get(_KEY)
            if declared is not None:
                value = declared.spec.check(self.OWNER, item.name, getattr(self, item.name))
                object.__setattr__(self, item.name, value)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Settings:
        """From flat names (nested groups filled from theirs); an unknown name is a ValueError."""
        known = {name for name, _ in flat_settings(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f"unknown setting {', '.join(unknown)}; known: "
                             f"{', '.join(sorted(known))}")
        return _build(cls, values)

    def flat(self) -> dict[str, Any]:
        """Every setting by its flat name, nested groups included."""
        out: dict[str, Any] = {}
        for item in dataclasses.fields(self):
            value = getattr(self, item.name)
            if isinstance(value, Settings):
                out.update(value.flat())
            elif _KEY in item.metadata:
                out[item.name] = value
        return out

    def replace(self, **changes: Any) -> Settings:
        """A copy with some flat names changed (checked like a new one)."""
        return type(self).from_mapping({**self.flat(), **changes})


def _build(cls: type[Settings], values: Mapping[str, Any]) -> Settings:
    kwargs: dict[str, Any] = {}
    for item in dataclasses.fields(cls):
        if not item.init:
            continue
        nested = _nested_type(item)
        if nested is not None:
            kwargs[item.name] = _build(nested, values)
        elif item.name in values:
            kwargs[item.name] = values[item.name]
    return cls(**kwargs)


def _nested_type(item: dataclasses.Field) -> type[Settings] | None:
    factory = item.default_factory
    if factory is not dataclasses.MISSING and isinstance(factory, type) and issubclass(factory, Settings):
        return factory
    return None


def flat_settings(cls: type[Settings]) -> Iterator[tuple[str, dataclasses.Field]]:
    """(flat name, field) of every setting of a settings class, nested groups in order; a
    name used twice in the tree is a TypeError (flat names are the node's parameter names)."""
    seen: set[str] = set()
    for name, item in _walk(cls):
        if name in seen:
            raise TypeError(f"{cls.__name__}: setting {name!r} is declared twice")
        seen.add(name)
        yield name, item


def _walk(cls: type[Settings]) -> Iterator[tuple[str, dataclasses.Field]]:
    for item in dataclasses.fields(cls):
        nested = _nested_type(item)
        if nested is not None:
            yield from _walk(nested)
        elif _KEY in item.metadata:
            yield item.name, item


def declared(item: dataclasses.Field) -> Setting:
    """The Setting of a settings field."""
    return item.metadata[_KEY]


def settings_table(cls: type[Settings], *, live: bool = False) -> str:
    """A Markdown table of a settings class (name, default, accepts, meaning, and with `live`
    whether it may change while a node runs), for docs/."""
    rows = ["| setting | default | accepts | meaning |" + (" live |" if live else ""),
            "|---|---|---|---|" + ("---|" if live else "")]
    for name, item in flat_settings(cls):
        what = declared(item)
        shown = _shown(item.default)
        rows.append(f"| `{name}` | `{shown}` | {what.spec.describe()} | {what.description} |"
                    + ((" yes |" if what.live else " no |") if live else ""))
    return "\n".join(rows) + "\n"


def _shown(default: Any) -> str:
    """A default as the docs write it: true, 'latest', [1.0, -1.0], 10000, 0.01."""
    if default is None:
        return "none"
    if isinstance(default, bool):
        return str(default).lower()
    if isinstance(default, str):
        return repr(default)
    if isinstance(default, tuple):
        return str(list(default))
    return str(default)


#: What a flag's value is called in --help, by kind (a choice lists its words instead).
_METAVARS = {"int": "N", "float": "X", "str": "TEXT", "strings": "ITEM", "floats": "X"}


def flag_of(name: str, item: dataclasses.Field) -> str:
    """The command-line flag of a setting: its Setting.flag, else --the-name-with-dashes."""
    return declared(item).flag or "--" + name.replace("_", "-")


def add_setting_flags(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup,
    cls: type[Settings],
    *,
    skip: tuple[str, ...] = (),
    defaults: Mapping[str, Any] | None = None,
    choices: Mapping[str, tuple[str, ...]] | None = None,
) -> list[str]:
    """A flag per setting of `cls` (flat names as dest; `skip` those a command writes itself),
    its description and accepted values as help, the default shown being `defaults`' or the
    field's. A flag not given leaves no attribute (settings_from_args fills the default); a
    true-or-false one comes as --name and --no-name. Returns the names added."""
    added = []
    for name, item in flat_settings(cls):
        if name in skip:
            continue
        what, default = declared(item), (defaults or {}).get(name, item.default)
        help_text = f"{what.description} ({what.spec.describe()}; default {_shown(default)})"
        options: dict[str, Any] = {"dest": name, "default": argparse.SUPPRESS,
                                   "help": help_text.replace("%", "%%")}  # argparse formats it
        kind = what.spec.kind
        if kind != "bool":
            options["metavar"] = _METAVARS.get(kind)
        if kind == "bool":
            options["action"] = argparse.BooleanOptionalAction
        elif kind in ("strings", "floats"):
            options.update(nargs="*", type=str if kind == "strings" else float)
        else:
            options["type"] = {"int": int, "float": float}.get(kind, str)
            listed = (choices or {}).get(name) or what.spec.choices
            if listed:
                options["choices"] = list(listed)
        parser.add_argument(flag_of(name, item), **options)
        added.append(name)
    return added


def settings_from_args(
    args: argparse.Namespace, cls: type[Settings], base: Mapping[str, Any] | None = None,
) -> Settings:
    """The settings the given flags ask for, over `base` (flat names) and the defaults; a
    refused value is a ValueError naming its flag."""
    items = dict(flat_settings(cls))
    given = {name: getattr(args, name) for name in items if hasattr(args, name)}
    try:
        return cls.from_mapping({**(base or {}), **given})
    except ValueError as error:
        name = str(error).split(" ", 1)[0]
        if name in given:
            raise ValueError(f"{flag_of(name, items[name])}: {error}") from error
        raise
