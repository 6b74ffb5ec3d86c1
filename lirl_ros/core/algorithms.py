"""The algorithm registry and the result every IRL algorithm returns.

Every algorithm is a module exposing ``fit(mdp, features, counts, *, seed=0, init=None,
**options) -> FitResult``; this registry maps user-facing names (``lirl fit --algorithm``, the
learner's ``algorithm`` parameter, ``lirl bench table2``) to them, imported lazily.
"""

from __future__ import annotations

import importlib
import inspect
import json
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .demos import DemonstrationCounts
from .mdp import MDP

__all__ = [
    "ALGORITHMS",
    "FitResult",
    "LinearRewardModel",
    "RewardModel",
    "check_options",
    "fit",
    "get_algorithm",
    "linear_fit_result",
    "parse_options",
    "positive_demonstrations",
    "warm_linear_weights",
]


class RewardModel(Protocol):
    """Anything that maps a feature matrix (S x F) to a reward (S,)."""

    def predict(self, features: np.ndarray) -> np.ndarray: ...


@dataclass
class LinearRewardModel:
    """r = features @ weights + bias: the model of every linear baseline."""

    weights: np.ndarray
    bias: float = 0.0

    def predict(self, features: np.ndarray) -> np.ndarray:
        return np.asarray(features, dtype=np.float64) @ self.weights + self.bias


@dataclass
class FitResult:
    """A learned reward over the training MDP's states, and how the fit went."""

    reward: np.ndarray
    algorithm: str
    seconds: float = 0.0
    iterations: int = 0
    objective: float = float("nan")
    converged: bool = True
    model: Any = None
    variance: np.ndarray | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Reward for another feature matrix (transfer to a new world)."""
        if self.model is None:
            raise ValueError(f"{self.algorithm} learned a per-state reward; it cannot transfer")
        return self.model.predict(features)


def positive_demonstrations(counts: DemonstrationCounts, algorithm: str) -> DemonstrationCounts:
    """The proficiency > 0 groups, which positive-only baselines learn from; none is an error."""
    positive = counts.subset(lambda level: level > 0)
    if positive.total == 0:
        raise ValueError(f"{algorithm} needs demonstrations with proficiency > 0")
    return positive

def warm_linear_weights(init: FitResult | None, n_features: int) -> np.ndarray | None:
    """A copy of an earlier linear fit's weights when it has n_features of them, else None."""
    model = None if init is None else init.model
    if isinstance(model, LinearRewardModel) and model.weights.shape == (n_features,):
        return np.array(model.weights, dtype=np.float64)
    return None


def linear_fit_result(
    algorithm: str,
    features: np.ndarray,
    model: LinearRewardModel,
    started: float,
    **fields: Any,
) -> FitResult:
    """The FitResult of a linear baseline: its reward on features, wall seconds since started."""
    return FitResult(
        reward=model.predict(features),
        algorithm=algorithm,
        seconds=time.perf_counter() - started,
        model=model,
        **fields,
    )


FitFunction = Callable[..., FitResult]

#: name -> (module, function). GPIRL is LIRL restricted to positive demonstrations.
ALGORITHMS: dict[str, tuple[str, str]] = {
    "lirl": ("lirl_ros.core.lirl", "fit"),
    "gpirl": ("lirl_ros.core.lirl", "fit_gpirl"),
    "maxent": ("lirl_ros.core.maxent", "fit"),
    "al": ("lirl_ros.core.al", "fit"),
    "sal": ("lirl_ros.core.al", "fit_supervised"),
    "mmp": ("lirl_ros.core.mmp", "fit"),
    "smmp": ("lirl_ros.core.mmp", "fit_supervised"),
    "birl": ("lirl_ros.core.birl", "fit"),
    "bnpfirl": ("lirl_ros.core.bnpfirl", "fit"),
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
    """Fit the named algorithm; every entry point (CLI, learner, bench) goes through here."""
    return get_algorithm(name)(mdp, features, counts, **options)


#: Not user options: the arguments every fit takes positionally, seed / init, which the
#: callers (lirl fit --seed, the learner's seed parameter and warm starts) pass themselves, and
#: the name a wrapper reports under (GPIRL's call of LIRL's fit).
_NOT_OPTIONS = {"mdp", "features", "counts", "seed", "init", "algorithm_name"}


def check_options(name: str, options: dict[str, Any]) -> None:
    """ValueError naming any option the algorithm does not take (every fit swallows **rest,
    so a misspelt option would otherwise be ignored without a word)."""
    parameters = inspect.signature(get_algorithm(name)).parameters.values()
    known = {
        p.name
        for p in parameters
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY) and p.name not in _NOT_OPTIONS
    }
    unknown = sorted(set(options) - known)
    if unknown:
        raise ValueError(
            f"{name} has no option {', '.join(map(repr, unknown))}; "
            f"its options: {', '.join(sorted(known))}"
        )


def parse_options(pairs: str | Iterable[str], algorithm: str | None = None) -> dict[str, Any]:
    """KEY=VALUE pairs (a list, or one string split on spaces and commas) to fit options.

    Values are JSON where they parse (3, 1e-6, true, "single") and strings otherwise, so
    ``scheme=single restarts=3`` gives {"scheme": "single", "restarts": 3}. Every user-facing
    entry point (``lirl fit --option``, the learner's ``options`` parameter, ``lirl replay``,
    ``lirl bench table2``) reads options through here. With `algorithm`, keys it does not
    take are an error (check_options).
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
        check_options(algorithm, options)
    return options
