"""Learning the demonstrators' proficiencies with the reward: LIRL's estimate_proficiency (issue 14).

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
agreement with the labels is positive (docs/lirl.md, 'Estimated proficiencies').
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
from collections.abc import Callable
from typing import Any

import numpy as np

from lirl_ros.core.algorithms.lirl import LIRLObjective
from lirl_ros.core.engine.demos import DemonstrationCounts, proficiency_reward_scale
from lirl_ros.core.engine.mdp import MDP

__all__ = [
    "DEFAULT_PROFICIENCY_PRIOR",
    "ProficiencyObjective",
    "group_name",
    "proficiency_of_scale",
]

#: Default proficiency_prior: moving a label from +1 to -1 costs 2 nats, which the
#: demonstrations of a wrongly labelled demonstrator outweigh (docs/results/proficiency).
DEFAULT_PROFICIENCY_PRIOR = 1.0
#: Least decrease of the negated objective (nats) for which flip_signs keeps a flipped run.
FLIP_GAIN = 1e-6
#: flip_signs' screen: a held run is given up once it has had SCREEN_FROM evaluations and its best
#: value, improving for the rest of its budget (iterations + 1 evaluations) at SCREEN_SAFETY
#: times its mean rate so far, would still not beat the best objective (docs/lirl.md, 'Flip
#: runs and their screen').
SCREEN_FROM = 5
SCREEN_SAFETY = 2.0
#: Step of the curvature difference in s (toward 0, so it stays inside [-1, 1]).
_CURVATURE_STEP = 1e-3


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


class ProficiencyObjective(LIRLObjective):
    """Objective (6) with each group's reward scale s_g a parameter, plus its prior.

    params = (u, log beta, log lambda, s); inducing leverage +1 throughout.
    """

    def __init__(
        self,
        mdp: MDP,
        features: np.ndarray,
        counts: DemonstrationCounts,
        inducing_states: np.ndarray,
        solver_tol: float = 1e-6,
        prior: float = DEFAULT_PROFICIENCY_PRIOR,
        previous: dict[str, dict[str, Any]] | None = None,
        inducing_multiplicity: np.ndarray | None = None,
    ) -> None:
        super().__init__(mdp, features, counts, inducing_states, 1.0, solver_tol,
                         inducing_multiplicity=inducing_multiplicity)  # fmt: skip
        keep = counts.n_demonstrations > 0
        self.given = counts.proficiencies[keep]
        self.labelled = np.isfinite(self.given)
        self.demonstrations = counts.n_demonstrations[keep]
        ids = [d for d, k in zip(counts.demonstrators, keep) if k]
        self.names = [group_name(d, g) for d, g in zip(ids, self.given)]
        self.prior_strength = float(prior)
        self.target = np.where(self.labelled, proficiency_reward_scale(np.nan_to_num(self.given)), 0)
        self.start_scales = self.target.copy()
        for g, name in enumerate(self.names):  # a warm refit starts where the last fit ended
            estimate = (previous or {}).get(name, {}).get("estimated")
            if estimate is not None and math.isfinite(estimate):
                self.start_scales[g] = float(proficiency_reward_scale(estimate))
        self.n_base = self.n_inducing + 1 + self.features.shape[1]
        self._held: dict[int, float] = {}
        self._evaluated_scales = self.start_scales  # the scales of the evaluation under way
        self._screen: _Screen | None = None
        self.given_up: list[str] = []  # groups whose flip run the screen stopped

    @property
    def n_groups(self) -> int:
        return len(self.given)

    def split(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return params[: self.n_inducing], params[self.n_inducing : self.n_base]

    def scales(self, params: np.ndarray) -> np.ndarray:
        """s_g = sin(pi l_g / 2) of each group."""
        return np.asarray(params[self.n_base :], dtype=np.float64)

    def bounds(self) -> list[tuple[float | None, float | None]]:
        """(-1, 1) per scale; (s, s) for a group flip_signs holds."""
        held = self._held
        scales = [(held[g], held[g]) if g in held else (-1.0, 1.0) for g in range(self.n_groups)]
        return super().bounds() + scales

    def initial_params(self, u: np.ndarray, beta: float = 5.0, lam: float = 1.0) -> np.ndarray:
        return self.complete(super().initial_params(u, beta, lam))

    def complete(self, params: np.ndarray) -> np.ndarray:
        """params with the starting scales appended if they have none (a warm start's x0)."""
        if len(params) == self.n_base:
            return np.concatenate([params, self.start_scales])
        return params

    def prior(self, scales: np.ndarray) -> tuple[float, np.ndarray]:
        """The proficiency prior and its gradient in s (zero for unlabelled groups)."""
        offset = np.where(self.labelled, scales - self.target, 0.0)
        return -0.5 * self.prior_strength * float(offset @ offset), -self.prior_strength * offset

    def evaluate(self, params: np.ndarray) -> tuple[float, np.ndarray, dict[str, float]]:
        scales = self.scales(params)
        self._evaluated_scales = scales
        # cos(pi/2 |l - 1|) = sin(pi l / 2) = s against every inducing output.
        self.group_correlation = np.repeat(scales[:, None], self.n_inducing, axis=1)
        value, gradient, parts = super().evaluate(params[: self.n_base])
        h, alpha = self._leverage_terms
        prior, prior_gradient = self.prior(scales)
        parts["proficiency_prior"] = prior
        return value + prior, np.concatenate([gradient, h.T @ alpha + prior_gradient]), parts

    def __call__(self, params: np.ndarray) -> tuple[float, np.ndarray]:
        value, gradient = super().__call__(params)
        if self._screen is not None:  # a held flip run (flip_signs)
            self._screen.see(value)
        return value, gradient

    def _likelihood(
        self, rewards: np.ndarray, same: list[float] | None = None
    ) -> tuple[float, np.ndarray]:
        """One soft-Bellman solve per distinct scale: equal scales make equal reward columns
        (LIRLObjective._likelihood shares the solve; each group keeps its occupancy solve)."""
        return super()._likelihood(rewards, self._evaluated_scales.tolist())

    def flip_signs(
        self,
        minimize: Callable[[np.ndarray], Any],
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
        Groups are tried one after another from the best point so far; `minimize` is the loose
        run (x0 -> scipy result, with this objective's bounds). With screen_iterations (the
        loose run's iteration limit) a run is given up early once it cannot win (_Screen; it
        counts its evaluations as iterations). Returns the params, the value, the iterations of
        the runs and the names of the groups flipped.
        """
        params, value = np.asarray(params, dtype=np.float64), float(value)
        iterations, flipped = 0, []
        for g in range(self.n_groups):
            scale = float(params[self.n_base + g])
            if scale == 0.0:
                continue  # no side to leave
            start = params.copy()
            start[self.n_base + g] = -1.0 if scale > 0 else 1.0
            self._held = {g: float(start[self.n_base + g])}
            warm = [copy.copy(solver) for solver in self.solvers]  # their state near `params`
            screen = None
            if screen_iterations is not None:
                screen = _Screen(value - FLIP_GAIN, screen_iterations + 1)
            self._screen = screen
            try:
                run = minimize(start)
            except _GiveUp:
                run = None
                self.given_up.append(self.names[g])
            finally:
                self._held, self._screen = {}, None
            iterations += len(screen.values) - 1 if run is None else int(run.nit)
            if run is not None and float(run.fun) < value - FLIP_GAIN:
                params, value = np.asarray(run.x, dtype=np.float64), float(run.fun)
                flipped.append(self.names[g])
            else:  # the next run starts near `params` again: so do the solvers
                self.solvers = warm
        return params, value, iterations, flipped

    def finish(self, params: np.ndarray, value: float) -> tuple[np.ndarray, float, dict[str, Any]]:
        """The fitted params with the sign anchored, the objective there, and the result info."""
        params = np.array(params, dtype=np.float64)
        scales = self.scales(params)
        gain = self.prior(-scales)[0] - self.prior(scales)[0]
        agreement = float(np.sum((self.demonstrations * scales * self.target)[self.labelled]))
        flip = gain > 1e-12 or (abs(gain) <= 1e-12 and agreement < 0)
        if flip:  # (u, s) -> (-u, -s): likelihood and GP term unchanged
            params[: self.n_inducing] *= -1.0
            params[self.n_base :] *= -1.0
            value += gain
        stds = self.proficiency_std(params)
        levels = proficiency_of_scale(self.scales(params))
        estimates = {
            name: {
                "given": float(given) if math.isfinite(given) else None,
                "estimated": float(level),
                "std": None if not math.isfinite(std) else float(std),
                "demonstrations": int(n),
            }
            for name, given, level, std, n in zip(
                self.names, self.given, levels, stds, self.demonstrations
            )
        }
        info = {
            "proficiency_estimates": estimates,
            "proficiency_sign_flipped": bool(flip),
            "proficiency_flips_given_up": list(self.given_up),
        }
        return params, value, info

    def proficiency_std(self, params: np.ndarray) -> np.ndarray:
        """1 / sqrt(-d^2 J / d l_g^2) per group with the reward fixed (NaN if not concave)."""
        try:
            _, gradient, _ = self.evaluate(params)
            scales = self.scales(params)
            step = np.where(scales > 0, -_CURVATURE_STEP, _CURVATURE_STEP)
            moved = params.copy()
            moved[self.n_base :] = scales + step
            _, moved_gradient, _ = self.evaluate(moved)
        except (np.linalg.LinAlgError, FloatingPointError):
            return np.full(self.n_groups, np.nan)
        d_s = gradient[self.n_base :]
        d_ss = (moved_gradient[self.n_base :] - d_s) / step
        half_pi_l = 0.5 * np.pi * proficiency_of_scale(scales)
        ds_dl = 0.5 * np.pi * np.cos(half_pi_l)
        d2s_dl2 = -((0.5 * np.pi) ** 2) * np.sin(half_pi_l)
        d_ll = d_ss * ds_dl**2 + d_s * d2s_dl2
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(d_ll < 0, 1.0 / np.sqrt(np.abs(d_ll)), np.nan)
