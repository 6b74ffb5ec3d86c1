"""A learned reward model applied to another world: its features found there by name.

A model knows the names (with their units) and ranges of the features it was trained on
(core.online.storage's model.npz). The world's columns are matched to them by name in any
order (core.worlds.features.match_features: a missing feature or another unit is an error
naming it; an unknown indicator the world's layer needs none of is 0); a unitless feature the model saw only as a fraction in [0, 1] must be one in the
world too, else it is on another scale (a layer in percent, say). The LIRL GP also says where
it knows nothing: its predictive variance, and the share of cells whose variance is above
FAR_VARIANCE of the prior's (beta: a point no inducing input informs has all of it), i.e.
whose features lie far from every inducing point.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.lirl import LIRLModel
from lirl_ros.core.algorithms.results import FitResult
from lirl_ros.core.worlds.features import match_features, matched_columns, parse_feature_name
from lirl_ros.core.worlds.mapworld import map_cell_features
from lirl_ros.core.worlds.pooling import map_cells_of

__all__ = ["FAR_VARIANCE", "AppliedReward", "MapReward", "apply_model", "feature_ranges",
           "reward_on_map"]

#: A cell is "far from every inducing point" when its predictive variance is above this share
#: of the prior variance beta (half of what the GP would not know at all).
FAR_VARIANCE = 0.5
#: Slack on a fraction's [0, 1] (rounding in pooling and in quantised layers).
_FRACTION_SLACK = 1e-6


@dataclass(frozen=True)
class AppliedReward:
    """A model's reward on another world, its GP variance (None for a linear model), the
    share of the world's free cells far from every inducing point (NaN without a variance)
    and, per feature, the share of free cells outside the range the model was trained on."""

    reward: np.ndarray
    variance: np.ndarray | None
    far_share: float
    outside_range: dict[str, float] = field(default_factory=dict)
    columns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def summary(self) -> str:
        """One line: where the world lies beyond what the model saw."""
        parts = []
        if self.variance is not None:
            parts.append(f"{self.far_share:.1%} of the free cells lie far from every inducing "
                         f"point (variance above {FAR_VARIANCE:g} of the prior's)")
        beyond = {n: s for n, s in self.outside_range.items() if s > 0}
        if beyond:
            worst = max(beyond, key=beyond.__getitem__)
            parts.append(f"{len(beyond)} features leave the trained range ({worst!r} on "
                         f"{beyond[worst]:.1%} of the cells)")
        return "; ".join(parts) or "every feature within the trained range"


def feature_ranges(world: Any) -> np.ndarray:
    """(F, 2) each feature's least and greatest value over the world's free cells: what a
    model trained there has seen (blocked cells are never visited)."""
    features = np.asarray(world.feature_matrix, dtype=np.float64)
    if world.blocked is not None:
        features = features[~np.asarray(world.blocked, bool)]
    return np.column_stack([features.min(axis=0), features.max(axis=0)])


def apply_model(fit: FitResult, feature_names: Sequence[str] | None,
                feature_ranges: np.ndarray | None, world: Any, *, model: str = "the model",
                world_name: str = "the world") -> AppliedReward:
    """The reward `fit`'s model gives `world` (any World), its features matched by name and
    held within `feature_ranges` (the model says nothing beyond what it saw: a GP would drift
    to its prior mean there, often above every learned reward, and routes would seek such
    cells); ValueError naming what does not fit (no names recorded, a missing feature,
    another unit or scale). `model` and `world_name` name the two in the messages."""
    if fit.model is None:
        raise ValueError(f"{model} holds a per-state {fit.algorithm} reward, no model to apply")
    if feature_names is None:
        raise ValueError(f"{model} records no feature names (saved before they were kept); "
                         "refit and save it again")
    columns = match_features(feature_names, world.feature_names, model=model, world=world_name)
    features = matched_columns(world.feature_matrix, columns)
    free = np.ones(len(features), bool) if world.blocked is None else ~np.asarray(world.blocked)
    outside: dict[str, float] = {}
    seen = features  # the variance says how far the world's own features lie from the data
    if feature_ranges is not None:
        _check_scales(feature_names, feature_ranges, features[free], world_name)
        low, high = feature_ranges[:, 0], feature_ranges[:, 1]
        beyond = (features[free] < low) | (features[free] > high)
        outside = {name: float(share) for name, share in zip(feature_names, beyond.mean(axis=0))}
        features = features.copy()
        features[free] = np.clip(features[free], low, high)  # blocked cells: never driven
    reward = np.asarray(fit.predict(features), dtype=np.float64)
    if not np.all(np.isfinite(reward)):
        raise ValueError(f"{model} gives non-finite rewards on {world_name}")
    variance, far = None, float("nan")
    if isinstance(fit.model, LIRLModel):
        variance = fit.model.variance(seen)
        far = float(np.mean(variance[free] > FAR_VARIANCE * fit.model.beta))
    return AppliedReward(reward, variance, far, outside, columns)


def _check_scales(names: Sequence[str], ranges: np.ndarray, features: np.ndarray,
                  world_name: str) -> None:
    """A unitless feature the model saw as a fraction must be a fraction in the world."""
    for j, name in enumerate(names):
        low, high = ranges[j]
        if parse_feature_name(name).unit or low < 0 or high > 1 or not len(features):
            continue
        least, most = float(features[:, j].min()), float(features[:, j].max())
        if least < -_FRACTION_SLACK or most > 1 + _FRACTION_SLACK:
            raise ValueError(f"feature {name!r} is a fraction in [0, 1] for the model, "
                             f"{world_name} has it in [{least:g}, {most:g}]: a different scale")


@dataclass(frozen=True)
class MapReward:
    """A learned reward on the input map's own cells, the map's blocked cells, and how it got
    there: "learned" (the learning cells are the map's), "predicted" (the model at each map
    cell's own features) or "drawn" (each learning cell's value on its map cells)."""

    reward: np.ndarray
    blocked: np.ndarray
    how: str


def reward_on_map(world: Any, reward: np.ndarray, fit: FitResult | None = None, *,
                  predict: bool = True, feature_names: Sequence[str] | None = None,
                  trained_ranges: np.ndarray | None = None) -> MapReward:
    """What goes back to the robot in the map's geometry. A world pooled onto coarser
    learning cells has its model predict each map cell from that cell's features (walls and
    layers at the map's resolution: docs/maps.md, "The cost map at the map's resolution") when
    `predict` and the fit has a model that applies; else each learning cell's value is drawn
    on its map cells, blocked learning cells taking their nearest free one's. feature_names
    and trained_ranges: the model's (default: the world's names and its free cells' ranges,
    what a fit on it was trained on)."""
    cells = map_cells_of(world)
    reward = np.asarray(reward, dtype=np.float64)
    if cells.pooling.factor == 1:
        return MapReward(reward, cells.map_blocked, "learned")
    features = map_cell_features(world) if predict and fit is not None else None
    if features is not None and fit.model is not None:
        try:
            names = world.feature_names if feature_names is None else feature_names
            ranges = feature_ranges(world) if feature_names is None else trained_ranges
            applied = apply_model(fit, names, ranges, features)
        except ValueError:  # a model that does not apply to these columns: drawn instead
            applied = None
        if applied is not None:
            return MapReward(applied.reward, cells.map_blocked, "predicted")
    blocked = world.blocked if world.blocked is not None else np.zeros(world.n_states, bool)
    drawn = cells.pooling.to_map(cells.pooling.fill_blocked(reward, blocked))
    return MapReward(drawn, cells.map_blocked, "drawn")
