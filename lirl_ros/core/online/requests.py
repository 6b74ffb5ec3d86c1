"""Where the next demonstrations should start: a request policy over the current model.

A demonstration teaches most where the leveraged GP is unsure of the reward along the states
it visits. The "visit" policy scores every start state s0 by the GP predictive variance summed
along a soft-optimal demonstration from s0, discounted:

    score(s0) = sum_s x_s0(s) var(s),   x_s0 = (I - gamma P_pi^T)^-1 e_s0,

where pi is the soft policy of the current reward (of sin(pi l / 2) r for a requested
proficiency l) and x_s0 the discounted occupancy from s0. Stacking all start vectors e_s0 as
the columns of the identity, the S scores are (I - gamma P_pi)^-1 var: one solve of the
transposed system, on the one factorisation mdp.occupancy uses (the S x S right-hand sides of
``mdp.occupancy(pi, I)`` reduced to a single one). With ``horizon`` H > 0 the sum stops after H
steps (H sparse products instead of the solve). "start" scores by the variance at s0 alone
and "random" by a seeded uniform draw: the baselines.

The top k are picked greedily with a spread: once a cell is picked, no other cell closer than
``spread`` (Chebyshev distance, in cells) is picked, so the k requests never crowd round one
cell; blocked cells are never requested. Ties break by a seeded permutation, so a plan is
deterministic given the seed. No ROS here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lirl_ros.core.engine.demos import proficiency_reward_scale
from lirl_ros.core.engine.mdp import MDP, WarmSoftSolver
from lirl_ros.core.worlds.world import GridGeometry, World

__all__ = ["POLICIES", "RequestPlan", "RequestPlanner", "pick_spread", "plan_requests",
           "score_starts", "visit_scores"]

#: Request policies: variance along the visits, variance at the start, uniform random.
POLICIES = ("visit", "start", "random")
#: Default least Chebyshev distance (cells) between two requested starts.
DEFAULT_SPREAD = 3


@dataclass(frozen=True)
class RequestPlan:
    """Requested start cells (the policy's best first, then any uniform draws), their scores
    under the policy and the policy that chose them."""

    cells: np.ndarray
    scores: np.ndarray
    policy: str
    proficiency: float = 1.0
    #: Why the plan fell back to another policy ("" when it did not).
    note: str = ""
    #: How many of the cells (the last ones) were drawn uniformly (random_share).
    uniform: int = 0

    def __len__(self) -> int:
        return len(self.cells)


def _free_mask(n_states: int, blocked: np.ndarray | None) -> np.ndarray:
    free = np.ones(n_states, dtype=bool)
    if blocked is not None:
        free &= ~np.asarray(blocked, dtype=bool)
    if not free.any():
        raise ValueError("every cell is blocked: nowhere to start a demonstration")
    return free


def score_starts(
    mdp: MDP,
    reward: np.ndarray | None,
    variance: np.ndarray | None,
    policy: str = "visit",
    *,
    blocked: np.ndarray | None = None,
    proficiency: float = 1.0,
    horizon: int = 0,
    rng: np.random.Generator | int | None = 0,
    tol: float = 1e-8,
    solver: WarmSoftSolver | None = None,
) -> np.ndarray:
    """(S,) scores of every start state under `policy`; blocked states score -inf.

    "visit" needs the reward and variance, "start" the variance; ValueError otherwise.
    `solver` (for this mdp) warm-starts the visit policy's soft solve from its last one.
    """
    if policy not in POLICIES:
        raise ValueError(f"request policy must be one of {POLICIES}, got {policy!r}")
    if horizon < 0:
        raise ValueError(f"horizon must be 0 (discounted to infinity) or positive, got {horizon}")
    n = mdp.n_states
    free = _free_mask(n, blocked)
    if policy == "random":
        scores = np.random.default_rng(rng).random(n)
    else:
        if variance is None:
            raise ValueError(f"request policy {policy!r} needs the model's variance")
        var = np.asarray(variance, dtype=np.float64)
        if var.shape != (n,) or not np.all(np.isfinite(var)):
            raise ValueError(f"variance must be {n} finite values")
        var = np.maximum(var, 0.0)
        if policy == "start":
            scores = var.copy()
        else:
            if reward is None:
                raise ValueError("request policy 'visit' needs the current reward")
            r = np.asarray(reward, dtype=np.float64)
            if r.shape != (n,):
                raise ValueError(f"reward must be {n} values, got {r.shape}")
            scaled = float(proficiency_reward_scale(proficiency)) * r
            if solver is None:
                pi = mdp.solve_soft(scaled, tol=tol).policy
            else:
                if solver.mdp is not mdp:
                    raise ValueError("the warm solver belongs to another MDP")
                pi = solver.solve(scaled).policy
            scores = visit_scores(mdp, pi, var, horizon)
    scores = np.where(free, scores, -np.inf)
    return scores


def visit_scores(mdp: MDP, policy: np.ndarray, values: np.ndarray, horizon: int = 0) -> np.ndarray:
    """sum_t gamma^t E_pi[values(s_t) | s_0 = s] for every s: all starts in one solve
    (horizon 0), or the first `horizon` steps by as many sparse products."""
    if horizon == 0:
        # (I - gamma P_pi) y = values is the transpose of the occupancy system.
        return mdp.occupancy_solver(policy).solve(values, trans="T")
    total = np.zeros_like(values)
    term = values.copy()
    for _ in range(horizon):
        total += term
        term = mdp.discount * (mdp.expected_next(term) * policy).sum(axis=1)
    return total


def pick_spread(
    scores: np.ndarray,
    geometry: GridGeometry,
    k: int,
    spread: int = DEFAULT_SPREAD,
    rng: np.random.Generator | int | None = 0,
) -> np.ndarray:
    """The k best cells no two closer than `spread` (Chebyshev) cells; -inf cells never.

    When the spread leaves fewer than k candidates, the rest are the best cells not yet picked
    (still never a -inf one). Ties break by a seeded permutation.
    """
    if k < 0:
        raise ValueError(f"k must not be negative, got {k}")
    scores = np.asarray(scores, dtype=np.float64)
    allowed = np.isfinite(scores)
    tie = np.random.default_rng(rng).permutation(len(scores))
    order = np.lexsort((tie, -np.where(allowed, scores, 0.0)))
    order = order[allowed[order]]
    width = geometry.width
    xs, ys = order % width, order // width
    open_ = np.ones(len(order), dtype=bool)
    picked: list[int] = []
    for i in range(len(order)):
        if len(picked) >= k:
            break
        if not open_[i]:
            continue
        picked.append(i)
        if spread > 1:
            near = (np.abs(xs - xs[i]) < spread) & (np.abs(ys - ys[i]) < spread)
            open_ &= ~near
    if len(picked) < k:  # the spread ran out of room: fill with the best remaining cells
        left = np.ones(len(order), dtype=bool)
        left[picked] = False
        picked.extend(np.flatnonzero(left)[: k - len(picked)].tolist())
    return order[np.array(picked, dtype=np.int64)] if picked else np.zeros(0, np.int64)


class RequestPlanner:
    """Plans for one world, warm-starting each visit solve from the last plan's (see above);
    with warm=False every plan solves cold (MDP.solve_soft), as plan_requests does."""

    def __init__(self, world: World, warm: bool = True, tol: float = 1e-8) -> None:
        self.world = world
        self.tol = tol
        self.solver = WarmSoftSolver(world.mdp, tol=tol) if warm else None

    def plan(
        self,
        reward: np.ndarray | None,
        variance: np.ndarray | None,
        k: int,
        policy: str = "visit",
        *,
        spread: int = DEFAULT_SPREAD,
        proficiency: float = 1.0,
        horizon: int = 0,
        seed: int = 0,
        random_share: float = 0.0,
    ) -> RequestPlan:
        """The k requested starts under the current model (reward, variance); the last
        round(random_share k) of them uniform draws (see above).

        Without a variance (an algorithm that gives none) or a reward (no fit yet) the plan
        falls back to "random" and says so in ``note``.
        """
        if not 0.0 <= random_share <= 1.0:
            raise ValueError(f"random_share must lie in [0, 1], got {random_share}")
        world = self.world
        note = ""
        if policy != "random" and (variance is None or (policy == "visit" and reward is None)):
            note = f"{policy!r} needs the model's {'variance' if variance is None else 'reward'}"
            policy_used = "random"
        else:
            policy_used = policy
        rng = np.random.default_rng(seed)
        scores = score_starts(world.mdp, reward, variance, policy_used, blocked=world.blocked,
                              proficiency=proficiency, horizon=horizon, rng=rng,
                              tol=self.tol, solver=self.solver)
        uniform = int(round(random_share * k)) if policy_used != "random" else 0
        cells = pick_spread(scores, world.geometry, k - uniform, spread, rng)
        if uniform:
            cells = np.concatenate([cells, _uniform_picks(scores, world.geometry, cells, uniform,
                                                          spread, rng)])
        return RequestPlan(cells, scores[cells], policy_used, float(proficiency), note, uniform)


def _uniform_picks(
    scores: np.ndarray, geometry: GridGeometry, taken: np.ndarray, k: int, spread: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """k uniform draws among the allowed (finite-score) cells not taken, those outside the
    spread of `taken` first; the same spread among the draws."""
    allowed = np.isfinite(scores)
    allowed[taken] = False
    xs, ys = np.arange(len(scores)) % geometry.width, np.arange(len(scores)) // geometry.width
    near = np.zeros(len(scores), dtype=bool)
    for cell in taken:
        near |= (np.abs(xs - xs[cell]) < spread) & (np.abs(ys - ys[cell]) < spread)
    draw = rng.random(len(scores))  # in [0, 1): a cell near a taken one ranks below every other
    return pick_spread(np.where(allowed, draw - near, -np.inf), geometry, k, spread, rng)


def plan_requests(
    world: World,
    reward: np.ndarray | None,
    variance: np.ndarray | None,
    k: int,
    policy: str = "visit",
    *,
    spread: int = DEFAULT_SPREAD,
    proficiency: float = 1.0,
    horizon: int = 0,
    seed: int = 0,
    random_share: float = 0.0,
) -> RequestPlan:
    """One cold plan for `world`: the same cells and scores for the same arguments whatever was
    planned before."""
    return RequestPlanner(world, warm=False).plan(
        reward, variance, k, policy, spread=spread, proficiency=proficiency, horizon=horizon,
        seed=seed, random_share=random_share)
