"""Goal-conditioned demonstrations: the path likelihood against a dense reference and a plain
iteration, its gradients against finite differences, what a negative proficiency means, and
the fits that use it (LIRL, GPIRL, MaxEnt) beside the paper's model."""

from __future__ import annotations

import numpy as np
import pytest
from finite_differences import assert_gradient

from lirl_ros.core import DemonstrationCounts, fit
from lirl_ros.core.algorithms.lirl import LIRLObjective, select_inducing_states
from lirl_ros.core.algorithms.maxent import objective as maxent_objective
from lirl_ros.core.engine.demos import END_GOAL, ROUTE_SEGMENT_STEPS, Demonstration
from lirl_ros.core.engine.goals import (
    DemonstratorOptions,
    GoalLikelihood,
    MoveGraph,
    PathSolver,
    chain_order,
    goal_likelihood_for,
)
from lirl_ros.core.io.files import load_demonstrations, save_demonstrations
from lirl_ros.core.worlds.mapworld import map_mdp


def grid(width: int, height: int, blocked_cells=(), determinism: float = 0.7):
    blocked = np.zeros(width * height, bool)
    blocked[list(blocked_cells)] = True
    return map_mdp(width, height, blocked, determinism, 0.9), blocked


def random_walks(graph: MoveGraph, blocked: np.ndarray, count: int, seed: int,
                 goals: str = "mixed", proficiency: float = 1.0) -> list[Demonstration]:
    """Walks of unit moves; every other one heads for a drawn cell instead of its end."""
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(~blocked)
    demos = []
    for k in range(count):
        state, states, actions = int(rng.choice(free)), [], []
        for _ in range(int(rng.integers(2, 7))):
            moves = [a for a in range(graph.successor.shape[1]) if graph.successor[state, a]
                     != state]
            action = int(rng.choice(moves))
            states.append(state)
            actions.append(action)
            state = int(graph.successor[state, action])
        goal = END_GOAL if goals == "end" or k % 2 == 0 else int(rng.choice(free))
        demos.append(Demonstration(states, actions, proficiency, goal=goal))
    return demos


def dense_adjacency(graph: MoveGraph) -> np.ndarray:
    adjacency = np.zeros((graph.n_states, graph.n_states))
    for s in range(graph.n_states):
        for t in graph.successor[s]:
            if t != s:
                adjacency[s, t] = 1.0
    return adjacency


def dense_reference(graph: MoveGraph, demos: list[Demonstration], reward: np.ndarray,
                    discount: float) -> float:
    """sum log P(path | start, goal) with G = (I - M)^-1 inverted densely."""
    n = graph.n_states
    log_w = -np.logaddexp(0.0, -reward) + np.log(discount / graph.degree)
    paths = np.linalg.inv(np.eye(n) - np.exp(log_w)[:, None] * dense_adjacency(graph))
    total = 0.0
    for demo in demos:
        end = graph.successor[demo.states[-1], demo.actions[-1]]
        goal = end if demo.goal == END_GOAL else demo.goal
        total += log_w[demo.states].sum() - np.log(paths[demo.states[0], goal])
        if end != goal:
            total += np.log(paths[end, goal])
    return float(total)


def likelihood_of(mdp, demos, discount=1.0):
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, 0.9)
    return GoalLikelihood(MoveGraph(mdp), counts.state_action, counts.routes, discount)


@pytest.mark.parametrize("discount", [1.0, 0.9])
def test_path_likelihood_matches_a_dense_inverse_and_its_gradient_finite_differences(
        discount: float) -> None:
    mdp, blocked = grid(5, 4, [7, 12])
    graph = MoveGraph(mdp)
    demos = random_walks(graph, blocked, 8, 0)
    likelihood = likelihood_of(mdp, demos, discount)
    reward = np.random.default_rng(1).normal(size=mdp.n_states)
    value, gradient = likelihood(0, reward)
    assert value == pytest.approx(dense_reference(graph, demos, reward, discount), rel=1e-10)
    assert_gradient(lambda r: likelihood(0, r)[0], gradient, reward)


def test_path_sums_agree_with_a_plain_iteration_of_the_goal_backup() -> None:
    """log G(s0, g) from the LU against z <- e_g + M z iterated from zero: every path to g."""
    mdp, blocked = grid(4, 4, [5])
    graph = MoveGraph(mdp)
    reward = np.random.default_rng(2).normal(size=mdp.n_states)
    demo = Demonstration([0, 1, 2], [2, 2, 1], 1.0, goal=15)  # a prefix toward cell 15
    likelihood = likelihood_of(mdp, [demo])
    log_w = likelihood.log_weights(reward)
    adjacency = np.zeros((16, 16))
    for s in range(16):
        for t in graph.successor[s]:
            if t != s:
                adjacency[s, t] = 1.0
    z = np.zeros(16)
    for _ in range(5000):
        z = np.eye(16)[15] + np.exp(log_w) * (adjacency @ z)
    expected = log_w[[0, 1, 2]].sum() + np.log(z[6]) - np.log(z[0])
    assert likelihood(0, reward)[0] == pytest.approx(expected, rel=1e-9)


def test_a_long_drive_keeps_a_finite_likelihood_where_plain_path_sums_underflow() -> None:
    mdp, _ = grid(420, 1, determinism=1.0)
    states = np.arange(400)
    demo = Demonstration(states, np.full(400, 2), 1.0, goal=END_GOAL)  # east, 400 cells
    likelihood = likelihood_of(mdp, [demo])
    reward = np.full(mdp.n_states, -1.0)
    step = np.exp(likelihood.log_weights(reward))[0]
    assert step**400 == 0.0 or step**400 < 1e-300  # beyond double precision unscaled
    value, gradient = likelihood(0, reward)
    assert np.isfinite(value) and np.all(np.isfinite(gradient))
    assert_gradient(lambda r: likelihood(0, r)[0], gradient, reward, coordinates=[0, 200, 399])


def test_a_drive_across_a_fine_map_scores_as_a_chain_of_errands_with_finite_sums() -> None:
    mdp, _ = grid(3100, 1, determinism=1.0)
    n = 3000  # at 5 cm, 150 m: one piece's path sum is 1e-2600, beyond any scaling
    drive = Demonstration(np.arange(n), np.full(n, 2), 1.0, goal=END_GOAL)
    whole = likelihood_of(mdp, [drive])
    counts = DemonstrationCounts.from_demonstrations([drive], mdp.n_states, mdp.n_actions, 0.9)
    assert counts.goal_directed and len(counts.routes[0]) == -(-n // ROUTE_SEGMENT_STEPS)
    reward = np.full(mdp.n_states, -1.0)
    assert np.exp(whole.log_weights(reward))[0] ** ROUTE_SEGMENT_STEPS > 1e-240  # in range
    value, gradient = whole(0, reward)
    assert np.isfinite(value) and np.all(np.isfinite(gradient))
    # The same as its errands given one by one, each heading for where the next begins.
    pieces = [Demonstration(np.arange(k, min(k + ROUTE_SEGMENT_STEPS, n)),
                            np.full(min(ROUTE_SEGMENT_STEPS, n - k), 2), 1.0, goal=END_GOAL)
              for k in range(0, n, ROUTE_SEGMENT_STEPS)]
    assert likelihood_of(mdp, pieces)(0, reward)[0] == pytest.approx(value, rel=1e-12)
    assert_gradient(lambda r: whole(0, r)[0], gradient, reward, coordinates=[0, 1500, 2999])


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_reward_is_refused_as_out_of_range_not_a_solver_crash(bad) -> None:
    mdp, blocked = grid(6, 4)
    likelihood = likelihood_of(mdp, random_walks(MoveGraph(mdp), blocked, 6, 0, goals="end"))
    reward = np.zeros(mdp.n_states)
    reward[3] = bad  # a line search's step too far: the objective refuses the point
    with pytest.raises(FloatingPointError):
        likelihood(0, reward)


@pytest.mark.parametrize("algorithm", ["lirl", "maxent"])
def test_a_fit_whose_objective_cannot_be_evaluated_at_its_start_says_so(monkeypatch,
                                                                        algorithm) -> None:
    mdp, blocked = grid(6, 4)
    demos = random_walks(MoveGraph(mdp), blocked, 6, 0, goals="end")
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, 0.9)
    features = np.eye(mdp.n_states)[:, :8]

    def out_of_range(self, group, reward):
        raise FloatingPointError("a goal's path sum under- or overflowed")

    monkeypatch.setattr(GoalLikelihood, "__call__", out_of_range)
    with pytest.raises(FloatingPointError, match="not finite where the fit starts"):
        fit(algorithm, mdp, features, counts, seed=0, demonstrator_model="goal")


def test_a_negative_demonstrator_heads_for_its_goal_through_what_the_expert_avoids() -> None:
    """Two equally long routes to one goal, one through low-reward cells: at proficiency -1
    (reward sin(-pi/2) r = -r) the low route is the likelier, at +1 the other."""
    mdp, _ = grid(3, 3, determinism=1.0)
    reward = np.zeros(9)
    reward[[1, 2]] = -3.0  # the top route 0 -> 1 -> 2 -> 5 -> 8 is costly
    top = Demonstration([0, 1, 2, 5], [2, 2, 1, 1], 1.0, goal=END_GOAL)
    left = Demonstration([0, 3, 6, 7], [1, 1, 2, 2], 1.0, goal=END_GOAL)
    for sign, likelier in ((1.0, left), (-1.0, top)):
        other = top if likelier is left else left
        assert likelihood_of(mdp, [likelier])(0, sign * reward)[0] > likelihood_of(
            mdp, [other])(0, sign * reward)[0]


def test_unreachable_goals_are_counted_and_staying_steps_refused() -> None:
    mdp, blocked = grid(5, 1, [2], determinism=1.0)  # a wall splits the corridor
    demo = Demonstration([0], [2], 1.0, goal=4)
    likelihood = likelihood_of(mdp, [demo])
    assert likelihood.unreachable == 1
    assert np.isfinite(likelihood(0, np.zeros(5))[0])
    with pytest.raises(ValueError, match="stay where they are"):
        likelihood_of(mdp, [Demonstration([0, 0], [0, 2], 1.0, goal=END_GOAL)])


def test_auto_uses_goals_only_when_every_demonstration_has_one() -> None:
    mdp, blocked = grid(5, 4)
    graph = MoveGraph(mdp)
    demos = random_walks(graph, blocked, 4, 3)
    plain = [Demonstration(d.states, d.actions, d.proficiency) for d in demos]
    counts = DemonstrationCounts.from_demonstrations(demos, 20, 5, 0.9)
    mixed = DemonstrationCounts.from_demonstrations(demos + plain[:1], 20, 5, 0.9)
    auto = DemonstratorOptions()
    assert goal_likelihood_for(mdp, counts, auto) is not None
    assert goal_likelihood_for(mdp, mixed, auto) is None
    assert goal_likelihood_for(mdp, counts, DemonstratorOptions("wandering")) is None
    with pytest.raises(ValueError, match="needs a goal"):
        goal_likelihood_for(mdp, mixed, DemonstratorOptions("goal"))


def test_lirl_objective_gradient_with_goals_matches_finite_differences() -> None:
    mdp, blocked = grid(6, 5, [8, 14])
    graph = MoveGraph(mdp)
    demos = random_walks(graph, blocked, 10, 4) + random_walks(graph, blocked, 6, 5,
                                                                proficiency=-1.0)
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, 5, 0.9)
    rng = np.random.default_rng(0)
    features = rng.normal(size=(mdp.n_states, 3))
    inducing = select_inducing_states(counts, features, rng, 12)
    objective = LIRLObjective(mdp, features, counts, inducing, 1.0, solver_tol=1e-12)
    assert objective.goals is not None
    params = np.concatenate([rng.normal(size=len(inducing)), [np.log(2.0)],
                             rng.normal(-1.0, 0.5, 3)])
    _, gradient, _ = objective.evaluate(params)
    assert_gradient(lambda x: objective.evaluate(x)[0], gradient, params)


def test_maxent_goal_objective_gradient_matches_finite_differences() -> None:
    mdp, blocked = grid(6, 5, [8])
    demos = random_walks(MoveGraph(mdp), blocked, 10, 6, goals="end")
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, 5, 0.9)
    design = np.column_stack([np.random.default_rng(1).normal(size=(mdp.n_states, 2)),
                              np.ones(mdp.n_states)])
    goals = goal_likelihood_for(mdp, counts, DemonstratorOptions(), merge=True)
    params = np.array([0.3, -0.2, 0.1])
    value, gradient = maxent_objective(params, mdp, design, counts.state_action.sum(axis=0),
                                       goals=goals)
    assert_gradient(lambda x: maxent_objective(x, mdp, design, counts.state_action.sum(axis=0),
                                               goals=goals)[0], gradient, params)


def test_fits_learn_a_costly_band_from_goal_directed_drives() -> None:
    """Drives go around a costly band (planned on the truth); every fit's learned reward is
    lower on the band than beside it, goal-conditioned, and says so in its info."""
    width, height = 9, 7
    mdp, _ = grid(width, height)
    band = np.zeros(width * height, bool)
    band[[y * width + 4 for y in range(1, 6)]] = True
    graph = MoveGraph(mdp)
    demos = []
    for y0, row in ((0, 0), (6, 6), (2, 0), (4, 6), (3, 0), (3, 6)):
        # From the west edge at row y0 to the top or bottom row, then east around the band.
        column = range(y0, row - 1, -1) if row < y0 else range(y0, row + 1)
        path = [y * width for y in column] + [row * width + x for x in range(1, width)]
        actions = [next(k for k in range(5) if graph.successor[a, k] == b)
                   for a, b in zip(path[:-1], path[1:])]
        demos.append(Demonstration(path[:-1], actions, 1.0, goal=END_GOAL))
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, 5, 0.9)
    features = np.column_stack([band, np.zeros(width * height)]).astype(float)
    for algorithm in ("maxent", "gpirl", "lirl"):
        options = {} if algorithm == "maxent" else {"scheme": "single"}
        result = fit(algorithm, mdp, features, counts, **options)
        assert result.info["demonstrator_model"] == "goal"
        assert result.reward[band].mean() < result.reward[~band].mean() - 0.1


def test_demos_npz_keeps_goals(tmp_path) -> None:
    demos = [Demonstration([0, 1], [2, 2], 1.0, goal=END_GOAL),
             Demonstration([3, 4], [2, 1], -1.0, goal=7), Demonstration([5], [0], 0.5)]
    path = tmp_path / "DEMOS.npz"
    save_demonstrations(path, demos)
    loaded = load_demonstrations(path)
    assert [d.goal for d in loaded] == [END_GOAL, 7, None]


@pytest.mark.parametrize("discount", [1.0, 0.9])
def test_diagonal_moves_weigh_their_length_against_a_dense_inverse(discount: float) -> None:
    """On an 8-connected map a move of length l out of s weighs w(s)^l (sqrt 2 for a
    diagonal): the path likelihood against a dense inverse, its gradient against finite
    differences."""
    blocked = np.zeros(20, bool)
    blocked[[7, 12]] = True
    mdp = map_mdp(5, 4, blocked, 0.7, 0.9, moves=8)
    graph = MoveGraph(mdp)
    assert not graph.unit_moves
    demos = random_walks(graph, blocked, 8, 0)
    assert any(a >= 5 for demo in demos for a in demo.actions)  # diagonal moves are scored
    likelihood = likelihood_of(mdp, demos, discount)
    reward = np.random.default_rng(1).normal(size=mdp.n_states)
    value, gradient = likelihood(0, reward)
    log_w = likelihood.log_weights(reward)  # a unit move's
    weights = np.zeros((20, 20))
    for s in range(20):
        for a, t in enumerate(graph.successor[s]):
            if t != s:
                weights[s, t] = np.exp(mdp.step_lengths[a] * log_w[s])
    paths = np.linalg.inv(np.eye(20) - weights)
    expected = 0.0
    for demo in demos:
        end = graph.successor[demo.states[-1], demo.actions[-1]]
        goal = end if demo.goal == END_GOAL else demo.goal
        expected += float(np.sum(mdp.step_lengths[demo.actions] * log_w[demo.states]))
        expected -= np.log(paths[demo.states[0], goal])
        if end != goal:
            expected += np.log(paths[end, goal])
    assert value == pytest.approx(expected, rel=1e-10)
    assert_gradient(lambda r: likelihood(0, r)[0], gradient, reward)


def walks_problem(width: int, height: int, blocked_cells: list[int], count: int, seed: int,
                  moves: int = 4) -> tuple:
    """A small map's MDP, its move graph and the counts of `count` random walks on it."""
    blocked = np.zeros(width * height, bool)
    blocked[blocked_cells] = True
    mdp = map_mdp(width, height, blocked, 0.7, 0.9, moves=moves)
    graph = MoveGraph(mdp)
    demos = random_walks(graph, blocked, count, seed)
    return mdp, graph, DemonstrationCounts.from_demonstrations(demos, mdp.n_states,
                                                               mdp.n_actions, 0.9)


@pytest.mark.parametrize("moves", [4, 8])
def test_goals_solved_in_parallel_blocks_sum_to_one_block(moves: int) -> None:
    """Blocks of two goals on the solve threads give one block's value and gradient."""
    mdp, graph, counts = walks_problem(6, 5, [7, 12, 22], 14, 3, moves)
    whole = GoalLikelihood(graph, counts.state_action, counts.routes)
    split = GoalLikelihood(graph, counts.state_action, counts.routes, block=2)
    assert len(np.unique(split.groups[0].goals)) > 4  # several blocks in flight
    reward = np.random.default_rng(4).normal(size=mdp.n_states)
    value, gradient = whole(0, reward)
    split_value, split_gradient = split(0, reward)
    assert split_value == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(split_gradient, gradient, rtol=1e-10, atol=1e-12)


def chained_walks(graph: MoveGraph, blocked: np.ndarray, count: int, seed: int,
                  proficiency: float = 1.0) -> list[Demonstration]:
    """Walks each starting where the last ended (a robot driving goal to goal); every fifth one
    is cut before the drawn goal it heads for (a prefix)."""
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(~blocked)
    state, demos = int(rng.choice(free)), []
    for k in range(count):
        states, actions = [], []
        for _ in range(int(rng.integers(4, 11))):
            action = int(rng.choice([a for a in range(graph.successor.shape[1])
                                     if graph.successor[state, a] != state]))
            states.append(state)
            actions.append(action)
            state = int(graph.successor[state, action])
        goal = int(rng.choice(free)) if k % 5 == 4 else END_GOAL
        demos.append(Demonstration(states, actions, proficiency, goal=goal))
    return demos


def test_goals_are_ordered_along_the_chains_of_drives() -> None:
    # drives 5 -> 9 -> 2 -> 7 (goal to goal), one more 1 -> 9, and a loop 4 -> 3 -> 4
    starts = np.array([9, 5, 2, 1, 4, 3])
    goals = np.array([2, 9, 7, 9, 3, 4])
    assert chain_order(starts, goals).tolist() == [9, 2, 7, 3, 4]


@pytest.mark.parametrize("block", [None, 3])
def test_drives_goal_to_goal_take_their_starts_rows_from_the_goals_solves(
        block: int | None, monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the moves are symmetric and a block's drives start at its own goals, the rows of G
    the gradient needs come from the goals' columns: the same value and gradient as the
    transposed solves, and fewer solves."""
    blocked = np.zeros(168, bool)
    blocked[[20, 33, 46, 100, 101, 102]] = True
    mdp = map_mdp(14, 12, blocked, 0.7, 0.9)
    graph = MoveGraph(mdp)
    assert graph.symmetric
    demos = chained_walks(graph, blocked, 18, 5)
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, 0.9)
    likelihood = GoalLikelihood(graph, counts.state_action, counts.routes, block=block)
    reward = np.random.default_rng(6).normal(size=mdp.n_states)
    solves: list[int] = []
    for name in ("solve", "solve_transposed"):
        original = getattr(PathSolver, name)
        monkeypatch.setattr(PathSolver, name, lambda self, rhs, original=original: (
            solves.append(rhs.shape[1]) or original(self, rhs)))
    value, gradient = likelihood(0, reward)
    reused = sum(solves)
    solves.clear()
    monkeypatch.setattr(PathSolver, "step_weight", property(lambda self: None))
    plain_value, plain_gradient = likelihood(0, reward)
    goals = len(np.unique(likelihood.groups[0].goals))
    assert sum(solves) == 2 * goals and reused < 1.8 * goals  # most transposed ones go
    assert value == pytest.approx(plain_value, rel=1e-12)
    np.testing.assert_allclose(gradient, plain_gradient, rtol=1e-9, atol=1e-12)
    monkeypatch.undo()
    assert_gradient(lambda r: likelihood(0, r)[0], gradient, reward)


@pytest.mark.parametrize("moves", [4, 8])
def test_the_value_alone_is_the_value_with_its_gradient(moves: int) -> None:
    mdp, graph, counts = walks_problem(7, 6, [8, 15, 26], 12, 8, moves)
    likelihood = GoalLikelihood(graph, counts.state_action, counts.routes, block=2)
    reward = np.random.default_rng(9).normal(size=mdp.n_states)
    assert likelihood.value(0, reward) == pytest.approx(likelihood(0, reward)[0], rel=1e-13)
    with pytest.raises(FloatingPointError, match="under- or overflowed"):
        likelihood.value(0, np.full(mdp.n_states, -1000.0))


def test_a_sampled_value_scales_the_sampled_routes_path_sums_up_to_all_routes() -> None:
    """value(sample=k) is the steps' term of every route plus the path sums' term of the
    routes to k evenly spaced goals, divided by their share of the routes; all goals: exact."""
    blocked = np.zeros(168, bool)
    blocked[[20, 33, 46, 100, 101, 102]] = True
    mdp = map_mdp(14, 12, blocked, 0.7, 0.9)
    graph = MoveGraph(mdp)
    demos = chained_walks(graph, blocked, 30, 7)
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, 0.9)
    likelihood = GoalLikelihood(graph, counts.state_action, counts.routes)
    reward = np.random.default_rng(3).normal(size=mdp.n_states)
    routes = likelihood.groups[0]
    full = likelihood.value(0, reward)
    assert likelihood.value(0, reward, sample=len(routes.distinct)) == full
    steps = float(routes.departures @ likelihood.log_weights(reward))
    paths = np.linalg.inv(np.eye(mdp.n_states) - np.exp(likelihood.log_weights(reward))[:, None]
                          * dense_adjacency(graph))
    kept = set(routes.distinct[np.unique(np.linspace(0, len(routes.distinct) - 1, 6).round()
                                         .astype(int))].tolist())
    chosen = np.isin(routes.goals, list(kept))
    terms = -np.log(paths[routes.starts, routes.goals]) + np.where(
        routes.prefix, np.log(paths[routes.ends, routes.goals]), 0.0)
    share = routes.weights[chosen].sum() / routes.weights.sum()
    expected = steps + float(routes.weights[chosen] @ terms[chosen]) / share
    assert likelihood.value(0, reward, sample=6) == pytest.approx(expected, rel=1e-9)
    assert expected != pytest.approx(full, rel=1e-6)  # an estimate, not the value


def test_a_refusal_in_a_parallel_block_is_raised_and_leaves_the_next_evaluation_alone() -> None:
    """A block whose path sums leave float range refuses the whole evaluation (raised once
    every block is done, in the calling thread), and the evaluation after it is unaffected."""
    blocked = np.zeros(30, bool)
    blocked[[7, 12, 22]] = True
    mdp = map_mdp(6, 5, blocked, 0.7, 0.9)
    graph = MoveGraph(mdp)
    demos = random_walks(graph, blocked, 14, 3)
    counts = DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions, 0.9)
    split = GoalLikelihood(graph, counts.state_action, counts.routes, block=2)
    assert len(np.unique(split.groups[0].goals)) > 4  # several blocks in flight
    reward = np.random.default_rng(4).normal(size=mdp.n_states)
    before = split(0, reward)
    with pytest.raises(FloatingPointError, match="under- or overflowed"):
        split(0, np.full(mdp.n_states, -1000.0))  # every step e^-1000: far below 1e-540
    after = split(0, reward)
    assert after[0] == before[0]
    np.testing.assert_array_equal(after[1], before[1])


def test_the_symmetric_transposed_solve_equals_a_second_lu() -> None:
    """Where every move can be taken back, A^-T b = D^-1 A^-1 D b: the same likelihood and
    gradient as solving with an LU of the transpose."""
    mdp, blocked = grid(6, 5, [7, 12, 22])
    graph = MoveGraph(mdp)
    assert graph.symmetric
    demos = random_walks(graph, blocked, 10, 5)
    likelihood = likelihood_of(mdp, demos)
    reward = np.random.default_rng(6).normal(size=mdp.n_states)
    value, gradient = likelihood(0, reward)
    graph.symmetric = False  # the general path: a second LU, of I - M's transpose
    general_value, general_gradient = likelihood(0, reward)
    assert general_value == pytest.approx(value, rel=1e-12)
    np.testing.assert_allclose(general_gradient, gradient, rtol=1e-10, atol=1e-12)
    assert not MoveGraph(map_mdp(6, 5, blocked, 0.7, 0.9, moves=8)).symmetric
