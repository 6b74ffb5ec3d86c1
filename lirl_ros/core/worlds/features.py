"""Feature names that carry their unit, and a model's features found in another world by name.

A reward learned on one map applies to another only if each feature means the same there, so a
feature's name says what it measures and in which unit: a trailing "(UNIT)" ("obstacle
clearance (m)") or a number with its unit ("obstacle clearance < 0.3 m"; an older world's
"obstacle < 3 cells"). A name without either is unitless: a layer's value (a fraction in [0, 1],
pooled as a mean over the learning cell), an indicator, an objectworld feature. Matching goes
by name in any order; a feature the model needs that the world lacks, or has in another unit
(same name but the unit), is an error naming it; a layer's "<layer> unknown" indicator that a
world lacks while it has the layer is 0 there (a map world adds the indicator only where its
layer has unknown cells: that world knows the layer everywhere). Map worlds' distance features
are metric (DISTANCE_BIN_METRES apart), so the same map at 5 cm and at 25 cm has the same
feature names.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "CLEARANCE",
    "DISTANCE_BIN_METRES",
    "KNOWN_EVERYWHERE",
    "UNKNOWN_SUFFIX",
    "FeatureName",
    "clearance_bins",
    "duplicate_names",
    "indicator_layer",
    "match_features",
    "matched_columns",
    "parse_feature_name",
    "unknown_indicator",
]

#: The map worlds' metric distance feature: centre of a cell to the nearest obstacle's edge.
CLEARANCE = "obstacle clearance (m)"
#: Width of a map world's clearance bins in metres, whatever the map's resolution: bin k is
#: [clearance < k * DISTANCE_BIN_METRES], k = 1..distance_bins.
DISTANCE_BIN_METRES = 0.1

#: A layer's indicator of its unknown cells is named "<layer>" + UNKNOWN_SUFFIX.
UNKNOWN_SUFFIX = " unknown"
#: match_features' column for an unknown indicator the world lacks but its layer has: all 0.
KNOWN_EVERYWHERE = -1

_UNIT = re.compile(
    r"^(?P<base>.*?)\s*(?:\((?P<paren>[^()]+)\)|(?P<number>[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"
    r"\s+(?P<word>[A-Za-z%]+))$"
)


@dataclass(frozen=True)
class FeatureName:
    """A feature name split into what it measures and its unit ("" without one)."""

    name: str
    base: str
    unit: str


def parse_feature_name(name: str) -> FeatureName:
    """Split "BASE (UNIT)" or "BASE NUMBER UNIT" (the number stays in the base's place)."""
    found = _UNIT.match(name)
    if found is None:
        return FeatureName(name, name, "")
    if found["paren"] is not None:
        return FeatureName(name, found["base"], found["paren"].strip())
    return FeatureName(name, found["base"], found["word"])


def unknown_indicator(layer: str) -> str:
    """The name of a layer's unknown-cells indicator column."""
    return layer + UNKNOWN_SUFFIX


def indicator_layer(name: str) -> str | None:
    """The layer an unknown-cells indicator column is of (None for another name)."""
    return name[: -len(UNKNOWN_SUFFIX)] if name.endswith(UNKNOWN_SUFFIX) else None


def clearance_bins(bins: int) -> list[tuple[float, str]]:
    """(threshold in metres, name) of clearance bins k = 1..bins, rounded so that every map
    spells and cuts them alike."""
    thresholds = (round(k * DISTANCE_BIN_METRES, 6) for k in range(1, bins + 1))
    return [(t, f"obstacle clearance < {t:g} m") for t in thresholds]


def duplicate_names(names: Sequence[str]) -> list[str]:
    """Names that appear more than once, in first-seen order."""
    seen: set[str] = set()
    twice: list[str] = []
    for name in names:
        if name in seen and name not in twice:
            twice.append(name)
        seen.add(name)
    return twice


def match_features(needed: Sequence[str], offered: Sequence[str], *, model: str = "the model",
                   world: str = "the world") -> np.ndarray:
    """The column of `offered` for each name in `needed` (so features[:, columns] is in the
    model's order; KNOWN_EVERYWHERE for an unknown indicator the world's layer needs none
    of); ValueError naming a feature that collides, is missing or has another unit. `model`
    and `world` say whose names are whose in the messages."""
    for names, whose in ((needed, model), (offered, world)):
        twice = duplicate_names(names)
        if twice:
            raise ValueError(f"{whose} has feature {twice[0]!r} more than once; features are "
                             "matched by name, so names must be unique")
    where = {name: column for column, name in enumerate(offered)}
    by_base: dict[str, list[FeatureName]] = {}
    for name in offered:
        parsed = parse_feature_name(name)
        by_base.setdefault(parsed.base, []).append(parsed)
    columns = []
    for name in needed:
        if name in where:
            columns.append(where[name])
            continue
        layer = indicator_layer(name)
        if layer and layer in where:
            columns.append(KNOWN_EVERYWHERE)
            continue
        parsed = parse_feature_name(name)
        other = [p for p in by_base.get(parsed.base, []) if p.unit != parsed.unit]
        if other:
            unit = other[0].unit or "no unit"
            raise ValueError(f"feature {name!r} of {model} is in {parsed.unit or 'no unit'}, "
                             f"{world} has {other[0].name!r} in {unit}: a different unit")
        raise ValueError(f"{world} lacks feature {name!r} that {model} needs (it has "
                         f"{_listed(offered)})")
    return np.asarray(columns, dtype=np.int64)


def matched_columns(feature_matrix: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """A world's feature matrix in match_features' columns (a copy; KNOWN_EVERYWHERE: 0)."""
    features = np.asarray(feature_matrix, dtype=np.float64)[:, columns]
    features[:, columns == KNOWN_EVERYWHERE] = 0.0
    return features


def _listed(names: Sequence[str], most: int = 8) -> str:
    shown = ", ".join(repr(n) for n in names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "") or "none"
