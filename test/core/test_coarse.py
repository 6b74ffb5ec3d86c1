"""The coarse start: a fine map's counts seen on coarse cells score as the same drives converted
on the coarse grid, and the learner's cold fit on a fine map starts from a coarse fit."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lirl_ros.core import DemonstrationCounts, ObjectWorld, sample_demonstrations
from lirl_ros.core.engine.goals import DemonstratorOptions, goal_likelihood_for, move_graph
from lirl_ros.core.online.config import LearnerConfig, RefitPolicy
from lirl_ros.core.online.refit import fit_on_world
from lirl_ros.core.robotlog.simulate import drive_routes, route_demonstrations
from lirl_ros.core.worlds.coarse import coarse_counts, coarse_world
from lirl_ros.core.worlds.zones import zoned_map


def fine_drives(moves: int, seed: int = 1, good: int = 12, bad: int = 4):
    fine = zoned_map(60, 40, seed, "terrain", resolution=0.05, moves=moves)
    rng = np.random.default_rng(seed)
    good = drive_routes(fine, 1.0, good, rng)
    bad = drive_routes(fine, -1.0, bad, rng)
    return fine, good, bad


def counts_on(world, good, bad) -> DemonstrationCounts:
    demos = route_demonstrations(world, good, 1.0) + route_demonstrations(world, bad, -1.0)
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, world.mdp.n_actions,
                                                   world.mdp.discount)


def test_fine_counts_on_coarse_cells_score_as_the_drives_converted_there() -> None:
    """Restricting the counts is converting the paths: where no drive crosses a cell the
    coarse grid blocks, both give every group the same goal-conditioned likelihood and
    gradient for any reward (4 moves: with 8 the conversion also cuts corners)."""
    fine, good, bad = fine_drives(4, good=60, bad=30)  # the planner's routes cut corners
    coarse = coarse_world(fine, 0.25)
    assert coarse is not None and coarse.geometry.resolution == pytest.approx(0.25)
    factor = 5
    cell_of = ((np.arange(fine.n_states) // fine.geometry.width) // factor
               * coarse.geometry.width + (np.arange(fine.n_states) % fine.geometry.width)
               // factor)

    successor = move_graph(fine.mdp).successor
    fine_demos = (route_demonstrations(fine, good, 1.0)
                  + route_demonstrations(fine, bad, -1.0))  # unit moves, each a drive's cells
    paths = [np.r_[d.states, successor[d.states[-1], d.actions[-1]]] for d in fine_demos]

    def clear(cells):  # out of every coarse-blocked cell, one segment, 2+ coarse moves
        seen = cell_of[cells]
        return (len(cells) < 200 and not coarse.blocked[seen].any()
                and np.count_nonzero(np.diff(seen)) >= 2)

    kept = [(d, p) for d, p in zip(fine_demos, paths) if clear(p)]
    assert sum(d.proficiency > 0 for d, _ in kept) >= 4 and any(d.proficiency < 0
                                                                for d, _ in kept)
    restricted = coarse_counts(fine, coarse, DemonstrationCounts.from_demonstrations(
        [d for d, _ in kept], fine.n_states, fine.mdp.n_actions, fine.mdp.discount))
    demos = [c for d, p in kept for c in coarse.path_to_demonstrations(
        fine.geometry.cell_centres(p)).with_proficiency(d.proficiency)]
    direct = DemonstrationCounts.from_demonstrations(demos, coarse.n_states,
                                                     coarse.mdp.n_actions, coarse.mdp.discount)
    np.testing.assert_array_equal(restricted.state_action, direct.state_action)
    np.testing.assert_array_equal(restricted.proficiencies, direct.proficiencies)
    options = DemonstratorOptions()
    ours = goal_likelihood_for(coarse.mdp, restricted, options)
    theirs = goal_likelihood_for(coarse.mdp, direct, options)
    reward = np.random.default_rng(2).normal(size=coarse.n_states)
    for group in range(len(direct.proficiencies)):
        value, gradient = ours(group, reward)
        expected_value, expected_gradient = theirs(group, reward)
        assert value == pytest.approx(expected_value, rel=1e-10)
        np.testing.assert_allclose(gradient, expected_gradient, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("moves", [4, 8])
def test_moves_into_coarse_blocked_cells_are_dropped_not_scored_as_stays(moves: int) -> None:
    fine, good, bad = fine_drives(moves, seed=3)
    coarse = coarse_world(fine, 0.25)
    restricted = coarse_counts(fine, coarse, counts_on(fine, good, bad))
    assert restricted.state_action[:, coarse.blocked].sum() == 0
    assert restricted.state_action[..., 0].sum() == 0  # no stay is ever counted
    likelihood = goal_likelihood_for(coarse.mdp, restricted, DemonstratorOptions())
    value, gradient = likelihood(0, np.zeros(coarse.n_states))
    assert np.isfinite(value) and np.all(np.isfinite(gradient))


def test_no_coarse_world_where_the_cells_are_not_at_least_twice_the_worlds() -> None:
    fine = zoned_map(30, 20, 0, "terrain", resolution=0.05)
    assert coarse_world(fine, 0.0) is None
    assert coarse_world(fine, 0.07) is None  # rounds to one cell of 5 cm
    assert coarse_world(fine, 0.1).geometry.resolution == pytest.approx(0.1)
    assert coarse_world(ObjectWorld.generate(8, 2, seed=0), 0.25) is None


def test_a_cold_learner_fit_on_a_fine_map_starts_from_a_coarse_fit() -> None:
    fine, good, bad = fine_drives(4)
    counts = counts_on(fine, good, bad)
    coarse = LearnerConfig(algorithm="maxent", refit=RefitPolicy(coarse_start=0.25))
    result = fit_on_world(coarse, fine, fine.feature_matrix, counts)
    assert result.info["coarse_start"] == pytest.approx(0.25)
    assert result.info["coarse_seconds"] > 0 and np.all(np.isfinite(result.reward))
    off = LearnerConfig(algorithm="maxent", refit=RefitPolicy(coarse_start=0.0))
    assert "coarse_start" not in fit_on_world(off, fine, fine.feature_matrix, counts).info
    warm = fit_on_world(coarse, fine, fine.feature_matrix, counts, init=result)
    assert "coarse_start" not in warm.info  # a warm refit starts from its last fit


def test_coarse_refine_bounds_the_run_on_the_maps_cells() -> None:
    algorithm = "lirl"
    fine, good, bad = fine_drives(4)
    counts = counts_on(fine, good, bad)
    policy = RefitPolicy(coarse_start=0.25)
    free = fit_on_world(LearnerConfig(algorithm=algorithm, refit=policy), fine,
                        fine.feature_matrix, counts)
    assert free.iterations > 2 and "coarse_refine" not in free.info
    capped = fit_on_world(
        LearnerConfig(algorithm=algorithm, refit=dataclasses.replace(policy, coarse_refine=2)),
        fine, fine.feature_matrix, counts)
    assert capped.info["coarse_refine"] == 2 and capped.info["coarse_start"] == 0.25
    assert 1 <= capped.iterations <= 2 and np.all(np.isfinite(capped.reward))
    # the same start: the capped run is the free one's first iterations, so it is no likelier
    assert capped.objective <= free.objective + 1e-9 * abs(free.objective)


def test_the_papers_wandering_demonstrator_gets_no_coarse_start() -> None:
    world = zoned_map(30, 20, 0, "terrain", resolution=0.05)
    rng = np.random.default_rng(0)
    demos = sample_demonstrations(world.mdp, world.true_reward, 6, 8, 1.0, rng)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states,
                                                     world.mdp.n_actions, world.mdp.discount)
    config = LearnerConfig(algorithm="maxent", refit=RefitPolicy(coarse_start=0.25))
    assert "coarse_start" not in fit_on_world(config, world, world.feature_matrix, counts).info
