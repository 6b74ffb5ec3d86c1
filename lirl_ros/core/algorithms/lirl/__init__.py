"""LIRL: inverse reinforcement learning with leveraged Gaussian processes (Lee, Choi, Oh).

The reward of a demonstrator with proficiency l is r_l = K_F(l),u K_uu^-1 u, where u are reward
values at inducing states carrying a leverage (the expert's +1 by default) and K is the
leveraged SE-ARD kernel. LIRL maximises objective (6) of the paper over u, beta and lambda:

    sum_groups log P(counts_i | r_i)                          (soft-Bellman IRL likelihood)
    - 1/2 u^T K_uu^-1 u - 1/2 log|K_uu| - m/2 log 2 pi        (GP marginal likelihood of u)
    - 1/2 tr(K_uu^-2) - sum_k log(lambda_k + 1)               (hyperparameter priors)

with analytic gradients and L-BFGS, restarts as Levine's toolkit does them. Demonstrations enter
only as per-proficiency (state, action) counts: one soft-Bellman solve and one sparse occupancy
solve per proficiency group per evaluation, whatever the number of demonstrations.

GPIRL (Levine et al. 2011) is exactly this objective given only the proficiency-1 groups
(``fit_gpirl``): with inducing leverage +1, K_F(1),u = K_ru and the leveraged kernel reduces to
SE-ARD.

Modules: ``inducing`` (where the inducing outputs sit), ``model`` (the fitted reward),
``objective`` (objective (6) and its gradient, given a proficiency strategy), ``proficiency``
(estimated proficiencies, the other strategy), ``schedule`` (the fit and its option groups),
``linalg`` (the GP's dense algebra).
"""

from lirl_ros.core.algorithms.lirl.inducing import (
    InducingOptions,
    distinct_rows_of,
    pivoted_cholesky,
    pivoted_inducing_states,
    select_inducing_states,
    unique_rows,
    visited_multiplicity,
)
from lirl_ros.core.algorithms.lirl.linalg import inverse_powers, robust_cholesky
from lirl_ros.core.algorithms.lirl.model import LIRLModel
from lirl_ros.core.algorithms.lirl.objective import (
    FixedLabels,
    LIRLObjective,
    ProficiencyStrategy,
)
from lirl_ros.core.algorithms.lirl.proficiency import (
    EstimatedProficiencies,
    ProficiencyOptions,
    proficiency_of_scale,
)
from lirl_ros.core.algorithms.lirl.schedule import (
    GPIRLOptions,
    LIRLOptions,
    ScheduleOptions,
    fit,
    fit_gpirl,
    fit_lirl,
)

__all__ = [
    "EstimatedProficiencies",
    "FixedLabels",
    "GPIRLOptions",
    "InducingOptions",
    "LIRLModel",
    "LIRLObjective",
    "LIRLOptions",
    "ProficiencyOptions",
    "ProficiencyStrategy",
    "ScheduleOptions",
    "distinct_rows_of",
    "fit",
    "fit_gpirl",
    "fit_lirl",
    "inverse_powers",
    "pivoted_cholesky",
    "pivoted_inducing_states",
    "proficiency_of_scale",
    "robust_cholesky",
    "select_inducing_states",
    "unique_rows",
    "visited_multiplicity",
]
