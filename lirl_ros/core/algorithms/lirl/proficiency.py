"""Learning the demonstrators' proficiencies with the reward: LIRL's estimate_proficiency, as a
proficiency strategy the objective is given (docs/lirl.md, 'Estimated proficiencies').

Each group (a demonstrator; a label where demonstrations carry no id) gets a reward scale
s_g = sin(pi l_g / 2) in [-1, 1], one more bounded L-BFGS-B variable beside (u, log beta,
log lambda). With the inducing outputs at leverage +1 the leveraged kernel gives the group the
reward K_F(l_g),u K_uu^-1 u = s_g r_expert, so

    d objective / d s_g = (group g's likelihood gradient in its reward) . r_expert
                        = sum_j h_jg alpha_j,   h = K_ru^T G (what the objective forms anyway),

and d/dl_g = (pi/2) cos(pi l_g / 2) times that: no extra soft-Bellman solve. s, not l, is the
variable because ds/dl = 0 at l = +-1, where every labelled demonstrator starts: in l (or in
l = sin(theta), or tanh) that start would be a stationary point the optimiser never leaves.

Prior: -1/2 proficiency_prior (s_g - sin(pi label_g / 2))^2 for labelled groups (0 leaves them
free, large keeps them fixed); flat for unlabelled ones (NaN), which start at s = 0.
Symmetry: (u, s) -> (-u, -s) leaves the likelihood and the GP term unchanged; after the fit the
sign the prior prefers is kept, and with a zero prior the one whose demonstration-weighted
agreement with the labels is positive.
Shared solves: groups whose scales are equal (labelled demonstrators start at +-1 and the bounds
hold many there) have the same reward, so one soft-Bellman solve serves them all; each keeps its
own occupancy solve (its pseudo start), which its s_g gradient needs.
Uncertainty: each group's likelihood depends on its own s_g only, so the objective's Hessian in
the proficiencies, the reward held fixed, is diagonal; one more gradient evaluation gives it by
a difference, and std_g = 1 / sqrt(-d^2 objective / d l_g^2) (None where not concave).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from lirl_ros.core.algorithms.lirl.objective import (
    Bound,
    FixedLabels,
    LIRLObjective,
    LooseRun,
    Minimised,
    nonempty_groups,
)
from lirl_ros.core.algorithms.results import FitInputs, FitResult
from lirl_ros.core.config import Settings, setting
from lirl_ros.core.engine.demos import DemonstrationCounts, proficiency_reward_scale

__all__ = [
    "DEFAULT_PROFICIENCY_PRIOR",
    "EstimatedProficiencies",
    "ProficiencyOptions",
    "group_name",
    "proficiency_of_scale",
]

#: Default proficiency_prior: moving a label from +1 to -1 costs 2 nats, which the
#: demonstrations of a wrongly labelled demonstrator outweigh.
DEFAULT_PROFICIENCY_PRIOR = 1.0
#: Least decrease of the negated objective (nats) for which flip_signs keeps a flipped run.
FLIP_GAIN = 1e-6
#: flip_signs' screen: a held run is given up once it has had SCREEN_FROM evaluations and its best
#: value, improving for the rest of its budget (iterations + 1 evaluations) at SCREEN_SAFETY
#: times its mean rate so far, would still not beat the best objective (docs/lirl.md,
#: 'Flip runs and their screen').
SCREEN_FROM = 5
SCREEN_SAFETY = 2.0
#: Step of the curvature difference in s (toward 0, so it stays inside [-1, 1]).
_CURVATURE_STEP = 1e-3
#: A prior gain at most this large (nats) is a tie, which the labels' agreement breaks.
_TIE = 1e-12


@dataclass(frozen=True)
class ProficiencyOptions(Settings):
    """LIRL's options on the demonstrators' proficiencies: the paper's fixed labels at an
    inducing leverage, or estimated ones."""

    OWNER: ClassVar[str] = "lirl option"

    inducing_leverage: float = setting(
        1.0, "leverage of the inducing outputs (+1: the expert's)", low=-1.0, high=1.0)
    estimate_proficiency: bool = setting(
        False, "learn each demonstrator's proficiency with the reward (groups by demonstrator "
        "id, else by label; unlabelled demonstrations allowed)")
    proficiency_prior: float = setting(
        DEFAULT_PROFICIENCY_PRIOR, "strength of the prior holding estimates near their labels "
        "(0: free)", low=0.0, high=1e6)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.estimate_proficiency and self.inducing_leverage != 1.0:
            raise ValueError("estimate_proficiency needs inducing_leverage 1 (the expert's)")

    def fit_inputs(self) -> FitInputs:
        """Estimating takes unlabelled demonstrations and groups them by demonstrator."""
        return FitInputs(accepts_unlabelled=self.estimate_proficiency,
                         groups_by_demonstrator=self.estimate_proficiency)

    def groups(self, counts: DemonstrationCounts) -> DemonstrationCounts:
        """The groups the fit learns: one per demonstrator when estimating, else the labels
        (ValueError if a demonstration has none)."""
        if self.estimate_proficiency:
            return counts.by_demonstrator()
        if counts.unlabelled:
            raise ValueError(
                f"{counts.unlabelled} demonstration(s) have no proficiency label (NaN); only "
                "lirl with estimate_proficiency=true can use them"
            )
        return counts

    def strategy(
        self, groups: DemonstrationCounts, init: FitResult | None
    ) -> FixedLabels | EstimatedProficiencies:
        """The objective's proficiency strategy; a warm estimate starts at init's estimates."""
        if not self.estimate_proficiency:
            return FixedLabels.of(groups)
        estimates = None if init is None else init.info.get("proficiency_estimates")
        return EstimatedProficiencies(groups, self.proficiency_prior, estimates)


def proficiency_of_scale(scale: np.ndarray | float) -> np.ndarray:
    """l = (2 / pi) arcsin(s): the proficiency whose reward scale sin(pi l / 2) is s."""
    return (2.0 / np.pi) * np.arcsin(np.clip(np.asarray(scale, dtype=np.float64), -1.0, 1.0))


def group_name(demonstrator: Any, label: float) -> str:
    """How a group is named in fit results: its demonstrator id, else its label."""
    if demonstrator is not None:
        return str(demonstrator)
    return "unlabelled" if math.isnan(label) else f"label {label:g}"


class _GiveUp(Exception):
    """Raised inside a held flip run that the screen says cannot beat the best objective."""


class _Screen:
    """The values one held flip run has reached, against the value it has to beat."""

    def __init__(self, target: float, budget: int) -> None:
        self.target, self.budget, self.values = target, budget, []

    def see(self, value: float) -> None:
        """Record an evaluation; _GiveUp if even SCREEN_SAFETY x the mean rate cannot win."""
        self.values.append(value)
        done = len(self.values)
        if done < SCREEN_FROM:
            return
        best = min(self.values)
        rate = (self.values[0] - best) / (done - 1)
        if best - self.target > SCREEN_SAFETY * rate * max(self.budget - done, 0):
            raise _GiveUp

    def watching(self, function: Minimised) -> Minimised:
        """`function`, each of its values seen by this screen first."""

        def screened(params: np.ndarray) -> tuple[float, np.ndarray]:
            value, gradient = function(params)
            self.see(value)
            return value, gradient

        return screened


class EstimatedProficiencies:
    """Each group's reward scale s_g a parameter of the objective, with its prior; inducing
    leverage +1 throughout."""

    keeps_soft_values = False  # a group per demonstrator: no level's soft values to reuse
    repivots = False  # the fit keeps its first pivoted rows

    def __init__(
        self,
        counts: DemonstrationCounts,
        prior: float = DEFAULT_PROFICIENCY_PRIOR,
        previous: dict[str, dict[str, Any]] | None = None,
    ) -> None:
        keep = nonempty_groups(counts)
        self.given = counts.proficiencies[keep]
        self.labelled = np.isfinite(self.given)
        self.demonstrations = counts.n_demonstrations[keep]
        ids = [d for d, k in zip(counts.demonstrators, keep, strict=True) if k]
        self.names = [group_name(d, g) for d, g in zip(ids, self.given, strict=True)]
        self.prior_strength = float(prior)
        self.target = np.where(self.labelled, proficiency_reward_scale(np.nan_to_num(self.given)), 0)
        self.start_scales = self.target.copy()
        for g, name in enumerate(self.names):  # a warm refit starts where the last fit ended
            estimate = (previous or {}).get(name, {}).get("estimated")
            if estimate is not None and math.isfinite(estimate):
                self.start_scales[g] = float(proficiency_reward_scale(estimate))
        self.given_up: list[str] = []  # groups whose flip run the screen stopped
        self.flipped: list[str] = []  # groups whose flip run refine kept

    @property
    def n_params(self) -> int:
        return len(self.given)

    def bounds(self) -> list[Bound]:
        return [(-1.0, 1.0)] * self.n_params

    def start(self) -> np.ndarray:
        return self.start_scales

    def correlation(self, params: np.ndarray, inducing_leverage: np.ndarray) -> np.ndarray:
        """cos(pi/2 |l - 1|) = sin(pi l / 2) = s against every inducing output."""
        if not np.all(inducing_leverage == 1.0):
            raise ValueError("estimated proficiencies need inducing leverage 1")
        return np.repeat(params[:, None], len(inducing_leverage), axis=1)

    def shared_solves(self, params: np.ndarray) -> list[float]:
        """Equal scales make equal reward columns: one soft-Bellman solve per distinct scale."""
        return params.tolist()

    def prior(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        """The proficiency prior and its gradient in s (zero for unlabelled groups)."""
        offset = np.where(self.labelled, params - self.target, 0.0)
        return -0.5 * self.prior_strength * float(offset @ offset), -self.prior_strength * offset

    def likelihood_gradient(
        self, params: np.ndarray, leverage_terms: np.ndarray, alpha: np.ndarray
    ) -> np.ndarray:
        """d/ds_g = sum_j h_jg alpha_j."""
        return leverage_terms.T @ alpha

    def refine(
        self,
        objective: LIRLObjective,
        run: LooseRun,
        params: np.ndarray,
        value: float,
        screen_iterations: int,
    ) -> tuple[np.ndarray, int]:
        """After the restarts, each group once more from the other side (flip_signs)."""
        params, _, iterations, self.flipped = self.flip_signs(
            objective, run, params, value, screen_iterations)
        return params, iterations

    def flip_signs(
        self,
        objective: LIRLObjective,
        run: LooseRun,
        params: np.ndarray,
        value: float,
        screen_iterations: int | None = None,
    ) -> tuple[np.ndarray, float, int, list[str]]:
        """Each group's other side: one loose run from `params` with that group's scale held at
        the opposite bound, kept where objective (6) (negated: `value`) comes out lower there.

        A demonstrator whose label (or first guess) is wrong starts the fit in the basin where
        the reward explains it as labelled; at that reward its own gradient pushes its scale
        back to the bound, so a free run started at the other sign returns. Held there, the
        reward refits to the group on the other side; the final run then frees it again.
        Groups are tried one after another from the best point so far; `run` is the loose
        run. With screen_iterations (the loose run's iteration limit) a run is given up early
        once it cannot win (_Screen; it counts its evaluations as iterations). Returns the
        params, the value, the iterations of the runs and the names of the groups flipped.
        """
        params, value = np.asarray(params, dtype=np.float64), float(value)
        iterations, flipped, base = 0, [], objective.n_base
        for g in range(self.n_params):
            scale = float(params[base + g])
            if scale == 0.0:
                continue  # no side to leave
            start = params.copy()
            start[base + g] = -1.0 if scale > 0 else 1.0
            bounds = objective.bounds()
            bounds[base + g] = (float(start[base + g]), float(start[base + g]))
            warm = [copy.copy(solver) for solver in objective.solvers]  # their state near params
            screen = None
            if screen_iterations is not None:
                screen = _Screen(value - FLIP_GAIN, screen_iterations + 1)
            try:
                result = run(objective if screen is None else screen.watching(objective), start,
                             bounds)
            except _GiveUp:
                result = None
                self.given_up.append(self.names[g])
            iterations += len(screen.values) - 1 if result is None else int(result.nit)
            if result is not None and float(result.fun) < value - FLIP_GAIN:
                params, value = np.asarray(result.x, dtype=np.float64), float(result.fun)
                flipped.append(self.names[g])
            else:  # the next run starts near `params` again: so do the solvers
                objective.solvers = warm
        return params, value, iterations, flipped

    def finish(
        self, objective: LIRLObjective, params: np.ndarray, value: float
    ) -> tuple[np.ndarray, float, dict[str, Any]]:
        """The fitted params with the sign anchored, the objective there, and the result info."""
        params = np.array(params, dtype=np.float64)
        scales = objective.proficiency_params(params)
        gain = self.prior(-scales)[0] - self.prior(scales)[0]
        agreement = float(np.sum((self.demonstrations * scales * self.target)[self.labelled]))
        flip = gain > _TIE or (abs(gain) <= _TIE and agreement < 0)
        if flip:  # (u, s) -> (-u, -s): likelihood and GP term unchanged
            params[: objective.n_inducing] *= -1.0
            params[objective.n_base :] *= -1.0
            value += gain
        stds = self.proficiency_std(objective, params)
        levels = proficiency_of_scale(objective.proficiency_params(params))
        estimates = {
            name: {
                "given": float(given) if math.isfinite(given) else None,
                "estimated": float(level),
                "std": None if not math.isfinite(std) else float(std),
                "demonstrations": int(n),
            }
            for name, given, level, std, n in zip(
                self.names, self.given, levels, stds, self.demonstrations, strict=True
            )
        }
        info = {
            "proficiency_estimates": estimates,
            "proficiency_sign_flipped": bool(flip),
            "proficiency_flips_given_up": list(self.given_up),
            "proficiency_groups_flipped": list(self.flipped),
        }
        return params, value, info

    def proficiency_std(self, objective: LIRLObjective, params: np.ndarray) -> np.ndarray:
        """1 / sqrt(-d^2 J / d l_g^2) per group with the reward fixed (NaN if not concave)."""
        base = objective.n_base
        try:
            _, gradient, _ = objective.evaluate(params)
            scales = objective.proficiency_params(params)
            step = np.where(scales > 0, -_CURVATURE_STEP, _CURVATURE_STEP)
            moved = params.copy()
            moved[base:] = scales + step
            _, moved_gradient, _ = objective.evaluate(moved)
        except (np.linalg.LinAlgError, FloatingPointError):
            return np.full(self.n_params, np.nan)
        d_s = gradient[base:]
        d_ss = (moved_gradient[base:] - d_s) / step
        half_pi_l = 0.5 * np.pi * proficiency_of_scale(scales)
        ds_dl = 0.5 * np.pi * np.cos(half_pi_l)
        d2s_dl2 = -((0.5 * np.pi) ** 2) * np.sin(half_pi_l)
        d_ll = d_ss * ds_dl**2 + d_s * d2s_dl2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(d_ll < 0, 1.0 / np.sqrt(np.abs(d_ll)), np.nan)
