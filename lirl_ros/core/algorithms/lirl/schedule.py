"""The fit: choose the inducing rows, run the restarts, refine, then one final run (docs/lirl.md,
'Fit schedule'); and LIRL's and GPIRL's options as typed groups, from which the registry's
per-option checks are derived.

A cold "toolkit" fit runs `restarts` loose L-BFGS runs from u ~ U(0, 1) (loose soft-Bellman
solves, few iterations), one more loose run from the best, lets the proficiency strategy refine
that point (estimated proficiencies: each group tried from the other side), moves pivoted rows
to the restarts' kernel, and ends with a tight run. A warm fit (init) starts from the last
model's reward and runs the final run alone, to warm_ftol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Protocol

import numpy as np
from scipy.optimize import OptimizeResult

from lirl_ros.core.algorithms.lirl.inducing import (
    InducingOptions,
    InducingSet,
    choose_inducing,
    pivoted_inducing_states,
    visited_multiplicity,
)
from lirl_ros.core.algorithms.lirl.model import LIRLModel, same_reward_outputs
from lirl_ros.core.algorithms.lirl.objective import (
    Bound,
    LIRLObjective,
    LooseRun,
    Minimised,
    ProficiencyStrategy,
)
from lirl_ros.core.algorithms.lirl.proficiency import ProficiencyOptions
from lirl_ros.core.algorithms.results import (
    REFUSED_VALUE,
    FitInputs,
    FitResult,
    IRLProblem,
    irl_algorithm,
    minimize_past_refusals,
)
from lirl_ros.core.config import Settings, group, setting
from lirl_ros.core.engine.demos import DemonstrationCounts
from lirl_ros.core.engine.goals import DemonstratorOptions, demonstrator_info, uses_goal_model

__all__ = [
    "GPIRLOptions",
    "LIRLOptions",
    "ScheduleOptions",
    "fit",
    "fit_gpirl",
    "fit_lirl",
    "repivot",
    "restart_outputs",
]

#: L-BFGS memory: corrections kept (docs/lirl.md, 'L-BFGS memory').
LBFGS_MEMORY = 40
#: L-BFGS ftol and gtol of the loose runs (restarts, the run from the best, flip runs).
LOOSE_FTOL = 1e-5
LOOSE_GTOL = 1e-4
#: L-BFGS gtol of the final run.
FINAL_GTOL = 1e-6


@dataclass(frozen=True)
class ScheduleOptions(Settings):
    """LIRL's options on the runs of a fit."""

    OWNER: ClassVar[str] = "lirl option"

    restarts: int = setting(5, "random starts u ~ U(0, 1) of scheme toolkit", low=0, high=100)
    scheme: str = setting(
        "toolkit", "toolkit: loose restarts, a run from the best, a tight final run; single: "
        "one tight run from u = 0", choices=("toolkit", "single"))
    solver_tol: float = setting(
        1e-6, "soft-Bellman residual of the final run", low=0.0, high=1.0, open_low=True)
    restart_solver_tol: float = setting(
        1e-4, "soft-Bellman residual of the loose runs", low=0.0, high=1.0, open_low=True)
    restart_iterations: int = setting(
        10, "L-BFGS iterations of each loose run", low=1, high=100_000)
    max_iterations: int = setting(
        500, "L-BFGS iterations of the final run", low=1, high=100_000)
    tight_ftol: float = setting(
        1e-6, "L-BFGS ftol of the final run of a cold fit", low=0.0, high=1.0, open_low=True)
    warm_ftol: float = setting(
        1e-5, "L-BFGS ftol of the one run of a warm fit", low=0.0, high=1.0, open_low=True)


@dataclass(frozen=True)
class LIRLOptions(Settings):
    """Every LIRL option, in its group (flat names: ``--option n_inducing=...``)."""

    schedule: ScheduleOptions = group(ScheduleOptions)
    inducing: InducingOptions = group(InducingOptions)
    proficiency: ProficiencyOptions = group(ProficiencyOptions)
    demonstrator: DemonstratorOptions = group(DemonstratorOptions)

    def fit_inputs(self) -> FitInputs:
        return self.proficiency.fit_inputs()


@dataclass(frozen=True)
class GPIRLOptions(Settings):
    """GPIRL's options: LIRL's but the proficiency group (fixed labels, leverage +1)."""

    schedule: ScheduleOptions = group(ScheduleOptions)
    inducing: InducingOptions = group(InducingOptions)
    demonstrator: DemonstratorOptions = group(DemonstratorOptions)


class FitProficiency(ProficiencyStrategy, Protocol):
    """What the fit needs of the proficiency strategy besides the objective's share."""

    keeps_soft_values: bool  # a warm refit reuses each proficiency level's soft values
    repivots: bool  # the objective may move onto more pivoted rows after the restarts

    def refine(self, objective: LIRLObjective, run: LooseRun, params: np.ndarray,
               value: float, screen_iterations: int) -> tuple[np.ndarray, int]: ...

    def finish(self, objective: LIRLObjective, params: np.ndarray,
               value: float) -> tuple[np.ndarray, float, dict[str, Any]]: ...


def lbfgs(
    function: Minimised,
    x0: np.ndarray,
    bounds: list[Bound],
    max_iterations: int,
    ftol: float,
    gtol: float,
) -> OptimizeResult:
    """One bounded L-BFGS run of a (value, gradient) function."""
    options = {"maxiter": max_iterations, "ftol": ftol, "gtol": gtol, "maxcor": LBFGS_MEMORY}
    return minimize_past_refusals(function, x0, method="L-BFGS-B", bounds=bounds,
                                  options=options)


def fit_lirl(
    problem: IRLProblem,
    inducing: InducingOptions,
    schedule: ScheduleOptions,
    proficiency: ProficiencyOptions,
    demonstrator: DemonstratorOptions | None = None,
) -> FitResult:
    """Fit LIRL to all proficiency groups of problem (GPIRL: to its experts).

    With init (an earlier LIRLModel result on features as wide) the fit continues from it: the
    old inducing states are kept, new visited states join, u starts at the old model's
    prediction (pivoted and distinct: at outputs giving the old reward exactly) and one run to
    warm_ftol follows.
    """
    counts, features = problem.counts, problem.features
    if counts.total == 0:
        raise ValueError(f"{problem.algorithm} needs at least one demonstration")
    groups = proficiency.groups(counts)
    rng = np.random.default_rng(problem.seed)
    demonstrator = demonstrator if demonstrator is not None else DemonstratorOptions()
    learned_level = inducing.reward_level == "learned" or (
        inducing.reward_level == "auto" and uses_goal_model(counts, demonstrator))
    previous = _previous_model(problem)
    if previous is not None and len(previous.theta) != features.shape[1] + 1 + learned_level:
        previous = None  # a model of the other kernel form: no warm start from it
    chosen = choose_inducing(counts, features, inducing, rng, previous)
    strategy: FitProficiency = proficiency.strategy(groups, problem.init)
    objective = LIRLObjective(problem.mdp, features, groups, chosen.states,
                              proficiency.inducing_leverage, schedule.solver_tol,
                              inducing_multiplicity=chosen.multiplicity,
                              proficiency=strategy, demonstrator=demonstrator,
                              learned_level=learned_level)
    if previous is not None and strategy.keeps_soft_values:
        _warm_solvers(objective, previous)
    starts = _starts(objective, chosen, previous, proficiency.inducing_leverage, schedule, rng)
    iterations = 0
    if len(starts) > 1:
        objective.set_solver_tol(max(schedule.restart_solver_tol, schedule.solver_tol))
        start, value, iterations = _restarts(objective, starts, schedule)
        start, more = strategy.refine(objective, _loose_run(schedule), start, value,
                                      schedule.restart_iterations)
        iterations += more
        if chosen.mode == "pivoted" and strategy.repivots:  # rows for the fitted kernel
            objective, start = repivot(objective, start, counts, inducing)
        objective.set_solver_tol(schedule.solver_tol)
    else:
        start = starts[0]
    ftol = schedule.warm_ftol if previous is not None else schedule.tight_ftol
    final = lbfgs(objective, start, objective.bounds(), schedule.max_iterations, ftol, FINAL_GTOL)
    if not final.fun < REFUSED_VALUE:  # a refused start stops L-BFGS at once: say so, learn nothing
        raise FloatingPointError(
            f"{problem.algorithm}: the objective is not finite where the fit starts (the "
            "likelihood's path sums or soft values leave float range); nothing was learned")
    iterations += int(final.nit)
    return _result(problem, objective, strategy, chosen.mode, final, iterations, previous)


def _previous_model(problem: IRLProblem) -> LIRLModel | None:
    """init's model when it is an LIRLModel on features as wide as these, else None."""
    init = problem.init
    previous = init.model if init is not None and isinstance(init.model, LIRLModel) else None
    if previous is not None and previous.inducing_features.shape[1] != problem.n_features:
        return None
    return previous


def _warm_solvers(objective: LIRLObjective, previous: LIRLModel) -> None:
    """Each group's soft-Bellman solves start at the last fit's values for its level."""
    if not previous.soft_values:
        return
    for solver, level in zip(objective.solvers, objective.proficiencies, strict=True):
        values = previous.soft_values.get(float(level))
        if values is not None and len(values) == objective.mdp.n_states:
            solver.v = values.copy()


def _starts(
    objective: LIRLObjective,
    chosen: InducingSet,
    previous: LIRLModel | None,
    inducing_leverage: float,
    schedule: ScheduleOptions,
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Where the runs start: the last model's reward (warm), u = 0 (single) or the restarts."""
    m = objective.n_inducing
    if previous is not None:
        return [_warm_start(objective, chosen, previous, inducing_leverage)]
    if schedule.scheme == "single" or schedule.restarts <= 0:
        return [objective.initial_params(np.zeros(m))]
    return [objective.initial_params(restart_outputs(rng, objective.multiplicity, m))
            for _ in range(schedule.restarts)]


def _warm_start(
    objective: LIRLObjective, chosen: InducingSet, previous: LIRLModel, inducing_leverage: float
) -> np.ndarray:
    """params giving the last model's reward: collapsed rows at the same leverage hold it
    exactly (same_reward_outputs), others take its prediction at the new inducing states."""
    features, states = objective.features, chosen.states
    u0 = None
    if chosen.collapsed and np.all(previous.inducing_leverage == inducing_leverage):
        u0 = same_reward_outputs(previous, states, features, objective.multiplicity)
    if u0 is None:
        u0 = previous.predict(features[states], float(inducing_leverage))
    return np.concatenate([u0, previous.theta, objective.proficiency.start()])


def restart_outputs(
    rng: np.random.Generator, multiplicity: np.ndarray | None, m: int
) -> np.ndarray:
    """A toolkit restart's u ~ U(0, 1) per inducing state; collapsed, the exact model's start
    seen on the rows: each row's output the mean of its n states' draws (docs/lirl.md,
    'Restarts where the exact model starts')."""
    if multiplicity is None:
        return rng.uniform(0.0, 1.0, m)
    counts = multiplicity.astype(np.int64)
    draws = rng.uniform(0.0, 1.0, int(counts.sum()))
    return np.add.reduceat(draws, np.r_[0, np.cumsum(counts)[:-1]]) / counts


def _loose_run(schedule: ScheduleOptions) -> LooseRun:
    """A loose run: restart_iterations L-BFGS iterations at the loose tolerances."""

    def run(function: Minimised, x0: np.ndarray, bounds: list[Bound]) -> OptimizeResult:
        return lbfgs(function, x0, bounds, schedule.restart_iterations, LOOSE_FTOL, LOOSE_GTOL)

    return run


def _restarts(
    objective: LIRLObjective, starts: list[np.ndarray], schedule: ScheduleOptions
) -> tuple[np.ndarray, float, int]:
    """A loose run from every start and one more from the best: (the better of those two
    points, its negated objective, the iterations)."""
    run = _loose_run(schedule)
    loose = [run(objective, x0, objective.bounds()) for x0 in starts]
    best = min(loose, key=lambda result: result.fun)
    again = run(objective, best.x, objective.bounds())
    iterations = sum(int(result.nit) for result in loose) + int(again.nit)
    start = again.x if again.fun <= best.fun else best.x
    return start, min(again.fun, best.fun), iterations


def repivot(
    objective: LIRLObjective,
    params: np.ndarray,
    counts: DemonstrationCounts,
    options: InducingOptions,
) -> tuple[LIRLObjective, np.ndarray]:
    """More pivoted rows at the restarts' hyperparameters, the old ones kept, and params moved
    onto them with the same reward (docs/lirl.md, 'Re-pivoting at the fitted hyperparameters');
    the objective's solvers and strategy carry over."""
    features, old = objective.features, objective.inducing_states
    u, theta = objective.split(params)
    inducing = pivoted_inducing_states(counts, features, options.inducing_budget,
                                       options.inducing_tolerance, old, theta)
    if len(inducing) == len(old):
        return objective, params
    leverage = float(objective.inducing_leverage[0])
    restarts = LIRLModel(old, features[old], objective.inducing_leverage, u, theta,
                         inducing_multiplicity=objective.multiplicity)
    multiplicity = None
    if objective.multiplicity is not None:
        multiplicity = visited_multiplicity(inducing, counts, features, theta)
    u_moved = same_reward_outputs(restarts, inducing, features, multiplicity)
    moved = LIRLObjective(objective.mdp, features, counts, inducing, leverage,
                          objective.solvers[0].tol, inducing_multiplicity=multiplicity,
                          proficiency=objective.proficiency,
                          demonstrator=objective.demonstrator,
                          learned_level=objective.learned_level)
    moved.solvers = objective.solvers  # their last values and factors
    moved.evaluations = objective.evaluations
    return moved, np.concatenate([u_moved, theta, objective.proficiency_params(params)])


def _result(
    problem: IRLProblem,
    objective: LIRLObjective,
    strategy: FitProficiency,
    mode: str,
    final: OptimizeResult,
    iterations: int,
    previous: LIRLModel | None,
) -> FitResult:
    """The fitted model, its reward and variance on the training features, and the info."""
    params, value, extra = strategy.finish(objective, final.x, float(-final.fun))
    u, theta = objective.split(params)
    soft_values = None
    if strategy.keeps_soft_values:
        soft_values = {float(level): solver.v for level, solver in
                       zip(objective.proficiencies, objective.solvers, strict=True)}
    states, features = objective.inducing_states, problem.features
    model = LIRLModel(states, features[states], objective.inducing_leverage, u, theta,
                      inducing_multiplicity=objective.multiplicity,
                      soft_values=soft_values)
    reward = model.predict(features)
    if not np.all(np.isfinite(reward)):
        raise FloatingPointError(f"{problem.algorithm} produced a non-finite reward")
    info = {
        "inducing_points": len(states),
        "inducing_rows": mode,
        "evaluations": objective.evaluations,
        "demonstrations_used": problem.counts.total,
        "proficiency_groups": len(objective.proficiencies),
        "warm_start": previous is not None,
        "message": str(final.message),
        **demonstrator_info(objective.goals),
        **extra,
    }
    return problem.result(reward, iterations=iterations, objective=value,
                          converged=bool(final.success), model=model,
                          variance=model.variance(features), info=info)


@irl_algorithm("lirl", settings=LIRLOptions, inputs=LIRLOptions.fit_inputs)
def fit(problem: IRLProblem, options: LIRLOptions) -> FitResult:
    """LIRL on every proficiency group (options: docs/algorithms.md, generated from the
    groups' settings)."""
    return fit_lirl(problem, options.inducing, options.schedule, options.proficiency,
                    options.demonstrator)


@irl_algorithm("gpirl", settings=GPIRLOptions)
def fit_gpirl(problem: IRLProblem, options: GPIRLOptions) -> FitResult:
    """GPIRL: LIRL (its options but the proficiency group: labels at leverage +1) on the
    proficiency-1 demonstrations only: the same code path."""
    experts = problem.counts.at(1.0)
    if experts.total == 0:
        raise ValueError("GPIRL needs at least one demonstration with proficiency 1")
    return fit_lirl(problem.with_counts(experts), options.inducing, options.schedule,
                    ProficiencyOptions(), options.demonstrator)
