"""Several worlds as one MDP (core.worlds.union): the union's soft-Bellman solve, likelihoods
and gradients are the worlds' own side by side (summed), counts lifted from each world are
those of the lifted demonstrations, features go by name, worlds that do not go together are
refused naming the world, and a joint fit over two maps' drives plans better routes on them
than a fit on each map alone."""

from __future__ import annotations

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, fit, sample_demonstrations
from lirl_ros.core.engine.demos import END_GOAL, Demonstration
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for
from lirl_ros.core.engine.likelihood import soft_log_likelihood
from lirl_ros.core.engine.mdp import MDP
from lirl_ros.core.robotlog.simulate import driven_demonstrations
from lirl_ros.core.worlds.limits import MAX_UNION_WORLDS
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.mapworld import MapWorld
from lirl_ros.core.worlds.union import WorldUnion
from lirl_ros.core.worlds.validation import random_pairs, route_regret, routes_on
from lirl_ros.core.worlds.world import GridGeometry, GridWorld, start_distribution
from lirl_ros.core.worlds.zones import zoned_map


def _drives(world: MapWorld, good: int, seed: int) -> list[Demonstration]:
    """Goal-to-goal drives as driven paths: `good` expert ones, a third as many inverted."""
    return driven_demonstrations(world, good, np.random.default_rng([seed, 3]))


def _counts(world, demos) -> DemonstrationCounts:
    mdp = world.mdp
    return DemonstrationCounts.from_demonstrations(demos, mdp.n_states, mdp.n_actions,
                                                   mdp.discount)


@pytest.fixture(scope="module")
def maps():
    """Two terrain maps of other sizes, seeds and motion noise, with their drives."""
    worlds = [generate_map(12, 10, 1, "terrain", determinism=0.9),
              generate_map(14, 9, 2, "terrain", determinism=0.6)]
    return worlds, [_drives(w, 4, k) for k, w in enumerate(worlds)]


def test_union_likelihoods_are_the_worlds_summed(maps):
    worlds, demos = maps
    union = WorldUnion(worlds)
    assert union.n_states == sum(w.n_states for w in worlds)
    parts = [_counts(w, d) for w, d in zip(worlds, demos)]
    counts = union.counts(parts)
    reward = np.random.default_rng(4).normal(size=union.n_states)
    rewards = union.split(reward)
    solved = union.mdp.solve_soft(reward, tol=1e-12)
    alone = [w.mdp.solve_soft(r, tol=1e-12) for w, r in zip(worlds, rewards)]
    np.testing.assert_allclose(solved.v, np.concatenate([s.v for s in alone]), atol=1e-9)
    options = DemonstratorOptions()  # drives carry goals: the goal-conditioned model too
    goals = goal_likelihood_for(union.mdp, counts, options)
    for group, level in enumerate(counts.proficiencies):
        joint = soft_log_likelihood(union.mdp, reward, counts.state_action[group], tol=1e-12)
        value, gradient = 0.0, []
        goal_value, goal_gradient = 0.0, []
        for world, r, part in zip(worlds, rewards, parts):
            own = part.at(level)  # a world without this group adds nothing
            if own.total == 0:
                gradient.append(np.zeros(world.n_states))
                goal_gradient.append(np.zeros(world.n_states))
                continue
            each = soft_log_likelihood(world.mdp, r, own.state_action[0], tol=1e-12)
            value, gradient = value + each.value, [*gradient, each.gradient]
            v, g = goal_likelihood_for(world.mdp, own, options)(0, r)
            goal_value, goal_gradient = goal_value + v, [*goal_gradient, g]
        assert joint.value == pytest.approx(value, rel=1e-10)
        np.testing.assert_allclose(joint.gradient, np.concatenate(gradient), atol=1e-9)
        v, g = goals(group, reward)
        assert v == pytest.approx(goal_value, rel=1e-10)
        np.testing.assert_allclose(g, np.concatenate(goal_gradient), atol=1e-12)
    assert len(counts.proficiencies) == 2 and counts.goal_directed


def test_counts_of_each_world_are_its_lifted_demonstrations(maps):
    worlds, demos = maps
    union = WorldUnion(worlds)
    tagged = [[Demonstration(d.states, d.actions, d.proficiency, f"robot {i % 2}", d.goal)
               for i, d in enumerate(ds)] for ds in demos]
    tagged[1][0] = Demonstration.unlabelled(tagged[1][0].states, tagged[1][0].actions,
                                            "robot 0", tagged[1][0].goal)
    lifted = [union.lift(k, d) for k, ds in enumerate(tagged) for d in ds]
    assert np.isnan(lifted[len(tagged[0])].proficiency)
    assert any(d.goal == END_GOAL for d in lifted)
    expected = _counts(union, lifted)
    merged = union.counts([_counts(w, ds) for w, ds in zip(worlds, tagged)])
    for got, want in ((merged, expected), (merged.by_demonstrator(), expected.by_demonstrator())):
        np.testing.assert_array_equal(got.proficiencies, want.proficiencies)
        assert got.demonstrators == want.demonstrators
        np.testing.assert_array_equal(got.state_action, want.state_action)
        np.testing.assert_allclose(got.discounted_visits, want.discounted_visits, rtol=1e-12)
        np.testing.assert_array_equal(got.start_counts, want.start_counts)
        np.testing.assert_array_equal(got.n_demonstrations, want.n_demonstrations)
        for a, b in zip(got.routes, want.routes):
            np.testing.assert_array_equal(a, b)
    assert merged.goal_directed and merged.unlabelled == 1


def _line(world_id: str, length: int, noisy: bool, names: tuple[str, ...]) -> GridWorld:
    """A 1 x length line: stay, right, left; noisy moves have three successors, exact ones one."""
    cells = np.arange(length)
    outcome = np.column_stack([cells, np.minimum(cells + 1, length - 1), np.maximum(cells - 1, 0)])
    if noisy:
        successors = np.broadcast_to(outcome[:, None, :], (length, 3, 3)).copy()
        probabilities = np.full((length, 3, 3), 0.1)
        probabilities[:, np.arange(3), np.arange(3)] = 0.8
    else:
        successors, probabilities = outcome[:, :, None].copy(), np.ones((length, 3, 1))
    features = np.column_stack([cells / length, (cells % 2).astype(float)])
    by_name = {"position": features[:, 0], "odd": features[:, 1]}
    return GridWorld(world_id, GridGeometry(length, 1), MDP(successors, probabilities, 0.9),
                     np.column_stack([by_name[n] for n in names]), names,
                     true_reward=features[:, 0])


def test_features_by_name_and_padded_successors():
    a = _line("a", 6, True, ("position", "odd"))
    b = _line("b", 5, False, ("odd", "position"))  # the other order, one successor each
    union = WorldUnion([a, b])
    assert union.feature_names == ("position", "odd")
    np.testing.assert_array_equal(union.feature_matrix,
                                  np.vstack([a.feature_matrix, b.feature_matrix[:, ::-1]]))
    np.testing.assert_array_equal(union.true_reward, np.concatenate([a.true_reward,
                                                                     b.true_reward]))
    reward = np.linspace(-1, 1, union.n_states)
    joint = union.mdp.solve_soft(reward, tol=1e-12).v
    alone = [w.mdp.solve_soft(r, tol=1e-12).v for w, r in zip((a, b), union.split(reward))]
    np.testing.assert_allclose(joint, np.concatenate(alone), atol=1e-9)
    assert not union.blocked.any()


def test_an_unknown_indicator_of_a_later_world_is_kept():
    known = generate_map(10, 10, 3, "rooms")  # roughness known everywhere
    layers = dict(known.layers)
    patchy = layers["roughness"].copy()
    patchy[:7] = np.nan
    other = MapWorld(known.geometry, known.occupancy, {**layers, "roughness": patchy})
    assert "roughness unknown" not in known.feature_names
    union = WorldUnion([known, other])
    column = union.feature_names.index("roughness unknown")
    first, second = union.split(union.feature_matrix)
    assert not first[:, column].any() and second[:7, column].all()


def test_worlds_that_do_not_go_together_are_refused():
    a = _line("a", 6, True, ("position", "odd"))
    with pytest.raises(ValueError, match=r"world 2 \(b\) lacks feature 'odd'"):
        WorldUnion([a, _line("b", 5, True, ("position",))])
    other = GridWorld("c", GridGeometry(6, 1), MDP(a.mdp.successors, a.mdp.probabilities, 0.8),
                      a.feature_matrix, a.feature_names)
    with pytest.raises(ValueError, match=r"world 2 \(c\) has discount 0.8"):
        WorldUnion([a, other])
    with pytest.raises(ValueError, match=f"more than the {MAX_UNION_WORLDS}"):
        WorldUnion([a] * (MAX_UNION_WORLDS + 1))
    with pytest.raises(ValueError, match="2 counts for 1 worlds"):
        WorldUnion([a]).counts([DemonstrationCounts(6, 3, 0.9)] * 2)


def test_objectworld_like_worlds_fit_jointly_through_the_registry():
    a, b = _line("a", 6, True, ("position", "odd")), _line("b", 5, True, ("position", "odd"))
    union = WorldUnion([a, b])
    parts = []
    for k, world in enumerate((a, b)):
        demos = sample_demonstrations(world.mdp, world.true_reward * 5, 12, 8, 1.0, k,
                                      start=start_distribution(world))
        parts.append(_counts(world, demos))
    result = fit("maxent", union.mdp, union.feature_matrix, union.counts(parts), seed=0)
    for world, reward in zip((a, b), union.split(result.reward)):
        assert np.corrcoef(reward, world.true_reward)[0, 1] > 0.9


# bench/bench_joint.py's maps (two zoned terrain maps a seed, 40 x 30 cells of 0.25 m, 4 good
# drives and one bad one each, 30 new errands a map), routed on each fit's cost map. The joint
# fit is not better on every map (docs/results/joint), so what is asserted is over the first
# four seeds' 8 maps: more maps better than worse, and a lower mean.
JOINT_SEEDS = range(4)


def test_a_joint_fit_plans_better_routes_than_each_map_alone():
    alone, together = np.zeros((len(JOINT_SEEDS), 2)), np.zeros((len(JOINT_SEEDS), 2))
    for row, seed in enumerate(JOINT_SEEDS):
        worlds = [zoned_map(40, 30, 2 * seed + k, "terrain", resolution=0.25) for k in (0, 1)]
        parts = [_counts(w, _drives(w, 4, 2 * seed + k)) for k, w in enumerate(worlds)]
        union = WorldUnion(worlds)
        shared = fit("lirl", union.mdp, union.feature_matrix, union.counts(parts), seed=seed)
        joint = union.split(shared.reward)
        for k, (world, part, reward) in enumerate(zip(worlds, parts, joint)):
            hidden = routes_on(world, world.true_reward)
            errands = random_pairs(world, 30, np.random.default_rng([seed, 9]), hidden)
            own = fit("lirl", world.mdp, world.feature_matrix, part, seed=seed)
            alone[row, k] = route_regret(world, own.reward, hidden, errands, own.free_reward)[0]
            together[row, k] = route_regret(world, reward, hidden, errands, shared.free_reward)[0]
    better = int(np.sum(together < alone - 1e-3))
    worse = int(np.sum(together > alone + 1e-3))
    assert better > worse and together.mean() < 0.9 * alone.mean(), (alone, together)
