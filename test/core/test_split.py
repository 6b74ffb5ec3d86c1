"""The likelihood of a union block by block (core.engine.split), in this process: LIRL's
objective and MaxEnt's, value and gradient, equal the whole union's to rounding for both
demonstrator models, on 4- and 8-connected maps and with a world of fewer moves than another;
a fit through the registry finds the split and agrees with the whole's; the caller's solvers
keep each group's soft values; terms whose split was closed refuse to evaluate."""

from __future__ import annotations

import numpy as np
import pytest
from joint_worlds import joint_problem

from lirl_ros.core import DemonstrationCounts, fit
from lirl_ros.core.algorithms import maxent
from lirl_ros.core.algorithms.lirl import LIRLObjective
from lirl_ros.core.engine.demos import END_GOAL, Demonstration
from lirl_ros.core.engine.goals import DemonstratorOptions
from lirl_ros.core.engine.likelihood import pseudo_start
from lirl_ros.core.engine.mdp import WarmSoftSolver
from lirl_ros.core.engine.split import LocalBlocks, SplitLikelihood, split_for, splitting
from lirl_ros.core.robotlog.simulate import driven_demonstrations
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.union import WorldUnion
from lirl_ros.core.worlds.world import GridGeometry
from lirl_ros.core.worlds.zones import zoned_map

TIGHT = 1e-12  # soft solves to rounding: the whole and its blocks stop at the same fixed point


@pytest.fixture(scope="module")
def problem():
    """Three terrain maps of other sizes and motion noise, their drives, and their union."""
    return joint_problem(3, 4)


def _split(union: WorldUnion) -> SplitLikelihood:
    return SplitLikelihood(union.mdp, [w.mdp for w in union.worlds], union.offsets, LocalBlocks())


def _lirl_objective(union: WorldUnion, counts, model: str) -> LIRLObjective:
    inducing = np.arange(0, union.n_states, 7)
    return LIRLObjective(union.mdp, union.feature_matrix, counts, inducing, solver_tol=TIGHT,
                         demonstrator=DemonstratorOptions(demonstrator_model=model))


@pytest.mark.parametrize("model", ["auto", "wandering"])
def test_lirl_objective_block_by_block_is_the_whole(problem, model):
    union, counts = problem
    whole = _lirl_objective(union, counts, model)
    split = _split(union)
    with splitting(split):
        parted = _lirl_objective(union, counts, model)
    assert parted.blocks is not None and whole.blocks is None
    assert (parted.goals is not None) == (model == "auto") == (whole.goals is not None)
    rng = np.random.default_rng(5)
    for _ in range(3):  # the second and third evaluations start warm
        params = whole.initial_params(rng.uniform(-1.0, 1.0, whole.n_inducing))
        value, gradient, parts = whole.evaluate(params)
        v, g, p = parted.evaluate(params)
        assert p["likelihood"] == pytest.approx(parts["likelihood"], rel=1e-10)
        assert v == pytest.approx(value, rel=1e-10)
        np.testing.assert_allclose(g, gradient, rtol=1e-10, atol=1e-10 * np.abs(gradient).max())
    if model == "wandering":  # the caller's solvers hold the union's soft values where the
        # group has demonstrations (a block solves none of the groups it does not hold)
        for group, (mine, theirs) in enumerate(zip(parted.solvers, whole.solvers)):
            held = [union.states(k) for k in range(len(union.worlds))
                    if counts.state_action[group, union.states(k)].any()]
            assert held
            for rows in held:
                np.testing.assert_allclose(mine.v[rows], theirs.v[rows], atol=1e-9)
    else:
        assert parted.goals.unreachable == whole.goals.unreachable


@pytest.mark.parametrize("model", ["auto", "wandering"])
def test_maxent_objective_block_by_block_is_the_whole(problem, model):
    union, counts = problem
    positive = counts.subset(lambda level: level > 0)
    state_action = positive.state_action.sum(axis=0)
    mdp, design = union.mdp, np.column_stack([union.feature_matrix, np.ones(union.n_states)])
    options = DemonstratorOptions(demonstrator_model=model)
    from lirl_ros.core.engine.goals import goal_likelihood_for

    goals = goal_likelihood_for(mdp, positive, options, merge=True)
    split = _split(union).terms(state_action[None],
                                None if goals is None else [np.concatenate(positive.routes)])
    start = pseudo_start(mdp, state_action)
    params = np.random.default_rng(2).normal(scale=0.3, size=design.shape[1])
    value, gradient = maxent.objective(params, mdp, design, state_action,
                                       solver=WarmSoftSolver(mdp, TIGHT), start=start, goals=goals)
    v, g = maxent.objective(params, mdp, design, state_action, solver=WarmSoftSolver(mdp, TIGHT),
                            split=split)
    assert v == pytest.approx(value, rel=1e-10)
    np.testing.assert_allclose(g, gradient, rtol=1e-10, atol=1e-10 * np.abs(gradient).max())


@pytest.mark.parametrize("algorithm", ["lirl", "maxent"])
def test_a_registry_fit_under_a_split_agrees_with_the_whole(problem, algorithm):
    union, counts = problem
    options = {"scheme": "single", "max_iterations": 30} if algorithm == "lirl" else {
        "max_iterations": 30}
    whole = fit(algorithm, union.mdp, union.feature_matrix, counts, seed=1, **options)
    split = _split(union)
    with splitting(split):
        assert split_for(union.mdp) is split
        parted = fit(algorithm, union.mdp, union.feature_matrix, counts, seed=1, **options)
    assert split_for(union.mdp) is None
    assert split.runner.blocks  # the fit did go block by block
    # Solves stop at the fit's tolerance (1e-6), block by block as the whole: the fits'
    # paths may part at that level, no further.
    assert parted.objective == pytest.approx(whole.objective, rel=1e-5)
    scale = np.abs(whole.reward).max()
    np.testing.assert_allclose(parted.reward, whole.reward, atol=1e-3 * scale)
    assert parted.info.get("goals_unreachable") == whole.info.get("goals_unreachable")


def test_a_split_must_cover_the_mdp(problem):
    union, _ = problem
    blocks = [w.mdp for w in union.worlds]
    with pytest.raises(ValueError, match="offsets"):
        SplitLikelihood(union.mdp, blocks, union.offsets[:-1], LocalBlocks())
    with pytest.raises(ValueError, match="block 0 has"):
        SplitLikelihood(union.mdp, blocks[::-1], union.offsets, LocalBlocks())


def _moving(mdp, state: int, target: int) -> int:
    """The action whose likeliest successor of `state` is `target` (whatever the action set)."""
    best = mdp.successors[state, np.arange(mdp.n_actions), np.argmax(mdp.probabilities[state],
                                                                      axis=1)]
    return int(np.flatnonzero(best == target)[0])


def test_a_world_with_fewer_moves_is_scored_with_the_unions_degree():
    """The goal model divides every step by the most moves any state has; a corridor alone
    has fewer than a terrain map, in a union it has the union's."""
    first = generate_map(12, 10, 1, "terrain", determinism=0.9)
    occupancy = np.full((3, 10), 100)
    occupancy[1] = 0  # one free row: two moves at most
    corridor = MapWorld(GridGeometry(10, 3, first.geometry.resolution), occupancy,
                        {"roughness": np.full(30, 0.2), "preferred_lane": np.zeros(30)},
                        determinism=0.9)
    union = WorldUnion([first, corridor])
    mdp = corridor.mdp
    east = [Demonstration(np.arange(11, 17), [_moving(mdp, s, s + 1) for s in range(11, 17)],
                          1.0, goal=END_GOAL)]
    parts = [DemonstrationCounts.from_demonstrations(
        driven_demonstrations(first, 3, np.random.default_rng(1)), first.n_states,
        first.mdp.n_actions, first.mdp.discount),
        DemonstrationCounts.from_demonstrations(east, mdp.n_states, mdp.n_actions, mdp.discount)]
    counts = union.counts(parts)
    whole = _lirl_objective(union, counts, "goal")
    runner = LocalBlocks()
    with splitting(SplitLikelihood(union.mdp, [w.mdp for w in union.worlds], union.offsets,
                                   runner)):
        parted = _lirl_objective(union, counts, "goal")
    (blocks,) = runner.blocks.values()
    assert [b.info.degree for b in blocks] == [4, 2] and parted.blocks.degree == 4
    params = whole.initial_params(np.random.default_rng(3).uniform(-1.0, 1.0, whole.n_inducing))
    value, gradient, _ = whole.evaluate(params)
    v, g, _ = parted.evaluate(params)
    assert v == pytest.approx(value, rel=1e-10)
    np.testing.assert_allclose(g, gradient, rtol=1e-10, atol=1e-10 * np.abs(gradient).max())


@pytest.mark.parametrize("model", ["auto", "wandering"])
def test_eight_connected_maps_split_to_rounding(model):
    """Diagonal moves (nine actions, moves sqrt 2 long in the goal model): the same sums."""
    worlds = [zoned_map(14, 10, k, "terrain", resolution=0.25, moves=8) for k in range(3)]
    parts = [DemonstrationCounts.from_demonstrations(
        driven_demonstrations(w, 4, np.random.default_rng([k, 3])), w.n_states,
        w.mdp.n_actions, w.mdp.discount) for k, w in enumerate(worlds)]
    union = WorldUnion(worlds)
    counts = union.counts(parts)
    whole = _lirl_objective(union, counts, model)
    params = whole.initial_params(np.random.default_rng(1).uniform(-1.0, 1.0, whole.n_inducing))
    value, gradient, _ = whole.evaluate(params)
    with splitting(_split(union)) as split:
        parted = _lirl_objective(union, counts, model)
        v, g, _ = parted.evaluate(params)
    assert union.mdp.n_actions == 9
    assert v == pytest.approx(value, rel=1e-10)
    np.testing.assert_allclose(g, gradient, rtol=1e-10, atol=1e-10 * np.abs(gradient).max())
    split.close()
    with pytest.raises(RuntimeError, match="split was closed"):  # terms outlive no split
        parted.evaluate(params)
