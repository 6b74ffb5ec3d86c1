"""What every IRL algorithm takes and returns, and the preamble they share.

An algorithm module declares its options as a typed settings class (core.config), writes
``fit(problem, options)`` and decorates it with ``irl_algorithm(name, settings=...)``, which
gives it the registry's signature ``fit(mdp, features, counts, *, seed=0, init=None, **options)
-> FitResult``: the inputs are gathered into one ``IRLProblem`` once, here, instead of at the
top of every fit, and the options into one checked settings object. The registry
(``algorithms``) only maps names to these functions; nothing here imports it.
"""

from __future__ import annotations

import functools
import inspect
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from scipy.optimize import minimize

from lirl_ros.core.algorithms.options import settings_meanings, settings_specs
from lirl_ros.core.config import Settings, flat_settings
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.mdp import MDP

__all__ = [
    "FREE_QUANTILE",
    "FitFunction",
    "FitInputs",
    "FitResult",
    "INPUT_NAMES",
    "IRLProblem",
    "LinearRewardModel",
    "REFUSED_VALUE",
    "RewardModel",
    "free_reward",
    "free_reward_of",
    "irl_algorithm",
    "minimize_past_refusals",
    "warm_linear_weights",
]

#: What an objective returns where it cannot be evaluated (path sums or soft values out of
#: float range): a large finite value, so L-BFGS's line search backs off from the point.
REFUSED_VALUE = 1e30
#: L-BFGS runs begun again from the best point after a run that met a refused value.
REFUSAL_RESTARTS = 3


class _BestSeen:
    """A (value, gradient) function that remembers its lowest evaluation and counts the
    refused ones (REFUSED_VALUE), which it gives L-BFGS as a wall just above the best value.

    Against 1e30 a line search interpolates a vanishing step and stalls; best + max(1, |best|)
    makes it back off by a usual factor. Before any finite value a refusal stays
    REFUSED_VALUE.
    """

    def __init__(self, function: Callable[..., tuple[float, np.ndarray]]) -> None:
        self.function = function
        self.best: tuple[float, np.ndarray, np.ndarray] | None = None
        self.refused = 0

    def __call__(self, x: np.ndarray, *args: Any) -> tuple[float, np.ndarray]:
        value, gradient = self.function(x, *args)
        if not value < REFUSED_VALUE:
            self.refused += 1
            if self.best is not None:
                return self.best[0] + max(1.0, abs(self.best[0])), np.zeros_like(gradient)
        elif self.best is None or value < self.best[0]:
            self.best = (float(value), np.array(x, dtype=np.float64), np.array(gradient))
        return value, gradient


def minimize_past_refusals(function: Callable[..., tuple[float, np.ndarray]], x0: np.ndarray,
                           **options: Any) -> Any:
    """scipy.optimize.minimize(function, x0, jac=True, **options); where a run met a refused
    value, begun again from its best point (fresh L-BFGS memory, at most REFUSAL_RESTARTS
    times) while that still lowers the value, ending at the best point evaluated.

    After a refused step L-BFGS's line search can leave for points far beyond float range
    and end there (docs/lirl.md, 'Refused steps'); a run that meets no refusal is returned as
    scipy gives it.
    """
    seen = _BestSeen(function)
    result = minimize(seen, x0, jac=True, **options)
    nit, nfev = int(result.nit), int(result.nfev)
    if not seen.refused or seen.best is None:
        return result
    for _ in range(REFUSAL_RESTARTS):
        before = seen.best[0]
        again = minimize(seen, seen.best[1], jac=True, **options)
        nit, nfev = nit + int(again.nit), nfev + int(again.nfev)
        result = again
        if not seen.best[0] < before - 1e-9 * max(1.0, abs(before)):
            break
    result.x, result.fun, result.jac = seen.best[1], seen.best[0], seen.best[2]
    result.message = (f"{result.message} (after {seen.refused} refused evaluations: the best "
                      "point evaluated)")
    result.nit, result.nfev = nit, nfev
    return result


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


#: A learned cost map's free space: rewards at least the good drivers' steps' 10th percentile
#: (free_reward_of; measured in docs/maps.md "Where free space starts").
FREE_QUANTILE = 0.1


def free_reward_of(reward: np.ndarray, visits: np.ndarray,
                   quantile: float = FREE_QUANTILE) -> float | None:
    """The reward a learned cost map calls free space: the `quantile` of the reward over the
    good demonstrators' steps (`visits`, how often they left each state). What experts drive
    through is acceptable ground, so cells as good cost nothing; the lowest share allows for
    the costly cells they must cross. None where no good demonstrator moved."""
    reward, visits = np.asarray(reward, np.float64), np.asarray(visits, np.float64)
    if reward.shape != visits.shape:
        raise ValueError(f"visits must have the reward's shape {reward.shape}, got {visits.shape}")
    if not 0.0 <= quantile <= 1.0:
        raise ValueError(f"quantile must be in [0, 1], got {quantile!r}")
    kept = np.flatnonzero(visits > 0)
    if not len(kept):
        return None
    order = kept[np.argsort(reward[kept], kind="stable")]
    share = np.cumsum(visits[order]) / visits[order].sum()
    return float(reward[order[min(np.searchsorted(share, quantile), len(order) - 1)]])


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
    #: The reward a cost map of it calls free space (core.worlds.mapio.free_reward_of, from
    #: the good demonstrators' steps); None: the best reward, as for a reward without data.
    free_reward: float | None = None

    def predict(self, features: np.ndarray) -> np.ndarray:
        """Reward for another feature matrix (transfer to a new world)."""
        if self.model is None:
            raise ValueError(f"{self.algorithm} learned a per-state reward; it cannot transfer")
        return self.model.predict(features)


def free_reward(fit: FitResult | None) -> float | None:
    """The free-space reward of a fit's cost maps; None (the best reward) without a fit."""
    return None if fit is None else fit.free_reward


FitFunction = Callable[..., FitResult]


@dataclass(frozen=True)
class FitInputs:
    """What a fit needs of its demonstrations, declared by the algorithm for its options, so
    that whoever reads demonstrations asks this instead of peeking at options."""

    #: Demonstrations without a proficiency label (NaN) are used, not refused.
    accepts_unlabelled: bool = False
    #: Demonstrations keep their demonstrator id: the fit groups by it.
    groups_by_demonstrator: bool = False


def warm_linear_weights(init: FitResult | None, n_features: int) -> np.ndarray | None:
    """A copy of an earlier linear fit's weights when it has n_features of them, else None."""
    model = None if init is None else init.model
    if isinstance(model, LinearRewardModel) and model.weights.shape == (n_features,):
        return np.array(model.weights, dtype=np.float64)
    return None


@dataclass(frozen=True)
class IRLProblem:
    """One fit's inputs: the MDP, float64 state features, the demonstrations, seed and warm start.

    ``started`` is when the fit began, so that ``result`` can report its wall time.
    """

    algorithm: str
    mdp: MDP
    features: np.ndarray
    counts: DemonstrationCounts
    seed: int = 0
    init: FitResult | None = None
    started: float = field(default_factory=time.perf_counter)

    @property
    def n_features(self) -> int:
        return int(self.features.shape[1])

    def positive(self, label: str) -> DemonstrationCounts:
        """The proficiency > 0 groups, which positive-only baselines learn from; none is an error."""
        positive = self.counts.subset(lambda level: level > 0)
        if positive.total == 0:
            raise ValueError(f"{label} needs demonstrations with proficiency > 0")
        return positive

    def negative(self) -> DemonstrationCounts:
        """The proficiency < 0 groups, which the supervised baselines (SAL, SMMP) push away from."""
        return self.counts.subset(lambda level: level < 0)

    def with_counts(self, counts: DemonstrationCounts) -> IRLProblem:
        """The same problem on a subset of the demonstrations (GPIRL's experts)."""
        return replace(self, counts=counts)

    def result(self, reward: np.ndarray, **fields: Any) -> FitResult:
        """The FitResult of this fit: its algorithm's name and the wall seconds since started."""
        seconds = time.perf_counter() - self.started
        return FitResult(reward=reward, algorithm=self.algorithm, seconds=seconds, **fields)

    def linear_result(self, model: LinearRewardModel, **fields: Any) -> FitResult:
        """The FitResult of a linear baseline: its model's reward on the training features."""
        return self.result(model.predict(self.features), model=model, **fields)


#: The parameters of every registered fit before its own options (the registry's contract).
_INPUTS: list[inspect.Parameter] = [
    inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=annotation)
    for name, annotation in (
        ("mdp", "MDP"),
        ("features", "np.ndarray"),
        ("counts", "DemonstrationCounts"),
    )
] + [
    inspect.Parameter("seed", inspect.Parameter.KEYWORD_ONLY, default=0, annotation="int"),
    inspect.Parameter(
        "init", inspect.Parameter.KEYWORD_ONLY, default=None, annotation="FitResult | None"
    ),
]
#: Their names: a fit's inputs, never options (callers pass seed and init themselves).
INPUT_NAMES = frozenset(p.name for p in _INPUTS)


def irl_algorithm(
    name: str,
    *,
    settings: type[Settings],
    inputs: Callable[[Any], FitInputs] | None = None,
) -> Callable[[Callable[..., FitResult]], FitFunction]:
    """Make ``fit(problem, options)`` the registry's ``fit(mdp, features, counts, *, seed=0,
    init=None, **options)``, reporting under `name`.

    Its options are the fields of `settings` (flat names, defaults, specs, descriptions), given
    to it as one settings object; the public signature lists them all, so help() and
    ``algorithms.check_options`` see exactly what the fit accepts. A variant (SAL, SMMP, GPIRL)
    takes its base's options by holding the same groups (core.config.group). The settings'
    own checks, cross-option rules included (their ``__post_init__``), are
    ``fit.option_check``. `inputs` (``fit.fit_inputs``) says, given the settings object, what
    the fit needs of its demonstrations (registry.fit_inputs).
    """

    def register(inner: Callable[..., FitResult]) -> FitFunction:
        @functools.wraps(inner)
        def fit(
            mdp: MDP,
            features: np.ndarray,
            counts: DemonstrationCounts,
            *,
            seed: int = 0,
            init: FitResult | None = None,
            **given: Any,
        ) -> FitResult:
            features = np.asarray(features, dtype=np.float64)
            problem = IRLProblem(name, mdp, features, counts, seed, init)
            return inner(problem, settings.from_mapping(given))

        options = [
            inspect.Parameter(option, inspect.Parameter.KEYWORD_ONLY, default=item.default,
                              annotation=item.type)
            for option, item in flat_settings(settings)
        ]
        fit.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
            _INPUTS + options, return_annotation="FitResult"
        )
        fit.option_specs = settings_specs(settings)  # type: ignore[attr-defined]
        fit.option_meanings = settings_meanings(settings)  # type: ignore[attr-defined]
        fit.option_check = settings.from_mapping  # type: ignore[attr-defined]
        fit.fit_inputs = (  # type: ignore[attr-defined]
            None if inputs is None else lambda values: inputs(settings.from_mapping(values))
        )
        return fit

    return register
