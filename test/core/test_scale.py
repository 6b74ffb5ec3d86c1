"""LIRL at map size (docs/lirl.md, 'Large maps'): inducing points on distinct feature rows, the
large-input prediction path and the SuperLU path of the engine, each pinned against the exact
one."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse.linalg as spla
from finite_differences import assert_gradient

from lirl_ros.core import DemonstrationCounts, ObjectWorld, fit, sample_demonstrations
from lirl_ros.core.algorithms.kernels import SquaredExponentialARD
from lirl_ros.core.algorithms.lirl import (
    InducingOptions,
    LIRLModel,
    LIRLObjective,
    distinct_rows_of,
    linalg,
    pivoted_cholesky,
    pivoted_inducing_states,
    select_inducing_states,
    unique_rows,
    visited_multiplicity,
)
from lirl_ros.core.algorithms.lirl import inducing as inducing_module
from lirl_ros.core.algorithms.lirl import objective as objective_module
from lirl_ros.core.algorithms.lirl.schedule import repivot, restart_outputs
from lirl_ros.core.engine.evd import evd
from lirl_ros.core.engine.mdp import PermutedLU, WarmSoftSolver, _SparseLayout
from lirl_ros.core.worlds.mapgen import generate_map
from lirl_ros.core.worlds.objectworld import _grid_mdp

#: The pivoting of a default fit (repivot's options).
PIVOTING = InducingOptions(inducing_budget=512, inducing_tolerance=1e-3)


def _counts(world, positive: int = 8, negative: int = 4, seed: int = 1):
    demos = sample_demonstrations(world.mdp, world.true_reward, positive, 8, 1.0, rng=seed)
    demos += sample_demonstrations(world.mdp, world.true_reward, negative, 8, -1.0, rng=seed + 1)
    return DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)


def _coarse(world: ObjectWorld) -> np.ndarray:
    """Features with many repeated rows: three thresholds of the colour distances."""
    return (world.distances[:, :, None] < np.array([1.0, 2.0, 4.0])).reshape(
        world.n_states, -1
    ).astype(np.float64)


@pytest.mark.parametrize("shape", [(200, 5), (300, 1), (1, 4), (0, 3), (50, 0)])
def test_unique_rows_is_numpys_unique_over_rows(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(3)
    values = rng.integers(-1, 2, size=shape).astype(np.float64)  # many repeated rows
    values[values == 0] = rng.choice([0.0, -0.0, 0.5], size=int((values == 0).sum()))
    expected = np.unique(values, axis=0, return_index=True, return_inverse=True)
    distinct, first, inverse = unique_rows(values)
    np.testing.assert_array_equal(distinct, expected[0])
    np.testing.assert_array_equal(first, expected[1])
    np.testing.assert_array_equal(inverse, expected[2].ravel())
    np.testing.assert_array_equal(distinct[inverse], values)


def test_distinct_inducing_has_one_state_per_visited_row_and_random_new_rows() -> None:
    world = ObjectWorld.generate(12, 2, 0)
    features = _coarse(world)
    counts = _counts(world)
    visits = counts.state_action.sum(axis=(0, 2))
    chosen = select_inducing_states(counts, features, np.random.default_rng(0), 0, distinct=True)
    rows = {tuple(r) for r in features[chosen]}
    assert len(rows) == len(chosen)  # no two inducing states share a row
    assert rows == {tuple(r) for r in features[visits > 0]}  # every visited row represented
    for state in chosen:  # the most visited state of its row stands for it
        same = np.all(features == features[state], axis=1) & (visits > 0)
        assert visits[state] == visits[same].max()
    more = select_inducing_states(counts, features, np.random.default_rng(0), 64, distinct=True)
    assert len({tuple(r) for r in features[more]}) == len(more)
    n_rows = len(np.unique(features, axis=0))
    assert len(more) == min(64, n_rows) and set(chosen) <= set(more)


def test_distinct_inducing_is_the_toolkit_set_exactly_when_no_row_repeats() -> None:
    world = ObjectWorld.generate(10, 2, 1)
    features = world.features("continuous") + 1e-3 * np.arange(world.n_states)[:, None]
    counts = _counts(world)
    for target, extra in ((0, 0), (64, 0), (10, 20)):
        toolkit = select_inducing_states(
            counts, features, np.random.default_rng(5), target, random_inducing=extra
        )
        distinct = select_inducing_states(
            counts, features, np.random.default_rng(5), target, random_inducing=extra,
            distinct=True,
        )
        np.testing.assert_array_equal(distinct, toolkit)
    # so the fits are bit-identical too
    a = fit("lirl", world.mdp, features, counts, inducing_rows="states", restarts=1)
    b = fit("lirl", world.mdp, features, counts, inducing_rows="distinct", restarts=1)
    np.testing.assert_array_equal(a.reward, b.reward)


def test_auto_keeps_the_toolkit_model_up_to_the_threshold() -> None:
    world = ObjectWorld.generate(10, 2, 2)
    features = _coarse(world)
    counts = _counts(world)
    a = fit("lirl", world.mdp, features, counts, restarts=1)
    b = fit("lirl", world.mdp, features, counts, inducing_rows="states", restarts=1)
    np.testing.assert_array_equal(a.reward, b.reward)
    assert a.info["inducing_rows"] == "states"
    with pytest.raises(ValueError, match="inducing_rows"):
        fit("lirl", world.mdp, features, counts, inducing_rows="rows")


def test_auto_switches_to_distinct_rows_past_the_threshold(monkeypatch) -> None:
    world = ObjectWorld.generate(10, 2, 2)
    features = _coarse(world)
    counts = _counts(world)
    monkeypatch.setattr(inducing_module, "DISTINCT_ROWS_FROM", 5)
    result = fit("lirl", world.mdp, features, counts, restarts=1)
    assert result.info["inducing_rows"] == "distinct"
    states = result.model.inducing_states
    assert len(np.unique(features[states], axis=0)) == len(states)


def test_objective_gradient_with_distinct_inducing_rows_matches_finite_differences() -> None:
    world = ObjectWorld.generate(8, 2, 3)
    features = _coarse(world)
    counts = _counts(world, positive=6, negative=4)
    rng = np.random.default_rng(0)
    inducing = select_inducing_states(counts, features, rng, 10, distinct=True)
    objective = LIRLObjective(world.mdp, features, counts, inducing, 1.0, solver_tol=1e-12)
    params = np.concatenate(
        [rng.normal(size=len(inducing)), [np.log(2.0)], rng.normal(-1.0, 0.5, features.shape[1])]
    )
    _, gradient, _ = objective.evaluate(params)
    assert_gradient(lambda x: objective.evaluate(x)[0], gradient, params)


def test_warm_refit_on_distinct_rows_keeps_old_states_and_adds_new_rows(monkeypatch) -> None:
    world = ObjectWorld.generate(12, 2, 4)
    features = _coarse(world)
    counts = _counts(world, positive=4, negative=2)
    first = fit("lirl", world.mdp, features, counts, inducing_rows="distinct", restarts=1)
    more = counts.copy()
    for demo in sample_demonstrations(world.mdp, world.true_reward, 8, 8, 1.0, rng=9):
        more.add(demo)
    warm, first_reward = _refit_recording_first_reward(
        monkeypatch, world, features, more, first, inducing_rows="distinct")
    # It starts at the last fit's reward exactly, with the grown rows' multiplicities.
    np.testing.assert_allclose(first_reward, first.model.predict(features), atol=1e-9)
    assert warm.model.inducing_multiplicity.sum() > first.model.inducing_multiplicity.sum()
    old, new = first.model.inducing_states, warm.model.inducing_states
    assert set(old) <= set(new)
    assert len(np.unique(features[new], axis=0)) == len(new)
    np.testing.assert_array_equal(distinct_rows_of(np.r_[old, old], features), np.sort(old))


def test_model_predicts_large_inputs_on_distinct_rows_as_the_dense_path(monkeypatch) -> None:
    world = ObjectWorld.generate(10, 2, 5)
    features = _coarse(world)
    result = fit("lirl", world.mdp, features, _counts(world), restarts=1)
    model = result.model
    dense_reward, dense_variance = model.predict(features), model.variance(features, 0.5)
    monkeypatch.setattr(linalg, "DENSE_ENTRIES", 7 * len(model.inducing_states))
    np.testing.assert_allclose(model.predict(features), dense_reward, rtol=0, atol=1e-12)
    np.testing.assert_allclose(model.variance(features, 0.5), dense_variance, atol=1e-12)


def test_sparse_lu_path_solves_the_exact_system() -> None:
    mdp = _grid_mdp(52, 0.7, 0.9)  # bandwidth 52 > 48: SuperLU, the lesser-fill order
    assert isinstance(mdp._system, _SparseLayout)
    rng = np.random.default_rng(0)
    policy = rng.dirichlet(np.ones(5), size=mdp.n_states)
    solver = mdp.occupancy_solver(policy)
    assert isinstance(solver, PermutedLU)
    start = rng.random(mdp.n_states)
    layout = mdp._system
    inverse = np.argsort(layout.order)
    matrix = layout.assemble(policy, mdp.probabilities, mdp.discount)[inverse][:, inverse]
    np.testing.assert_allclose(solver.solve(start), spla.spsolve(matrix.tocsc(), start),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(solver.solve(start, "T"), spla.spsolve(matrix.T.tocsc(), start),
                               rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(mdp.apply_system(policy, solver.solve(start)), start, atol=1e-10)
    reward = rng.normal(size=mdp.n_states)
    newton = mdp.solve_soft(reward, tol=1e-10)
    iterated = mdp.solve_soft(reward, tol=1e-10, method="iterate")
    np.testing.assert_allclose(newton.v, iterated.v, atol=1e-8)


def _rounded(world: ObjectWorld) -> np.ndarray:
    """Continuous features with some repeated rows (distances rounded to halves)."""
    return np.round(2.0 * world.features("continuous")) / 2.0


def _visited_rows(counts, features: np.ndarray) -> np.ndarray:
    return np.unique(features[counts.state_action.sum(axis=(0, 2)) > 0], axis=0)


def test_pivoted_selection_picks_distinct_visited_well_spread_rows_within_the_budget() -> None:
    world = ObjectWorld.generate(16, 2, 0)
    features = _rounded(world)
    counts = _counts(world, positive=24, negative=8)
    visits = counts.state_action.sum(axis=(0, 2))
    rows = _visited_rows(counts, features)
    assert len(rows) > 30
    for budget in (5, 12, 30):
        chosen = pivoted_inducing_states(counts, features, budget, tolerance=0.0)
        assert len(chosen) == budget and np.all(visits[chosen] > 0)
        assert len(np.unique(features[chosen], axis=0)) == budget  # one state per row
    # Well spread: its covering radius over the visited rows beats random picks of the size.
    chosen = pivoted_inducing_states(counts, features, 12, tolerance=0.0)

    def radius(points: np.ndarray) -> float:
        return float(np.sqrt(((rows[:, None] - points[None]) ** 2).sum(-1)).min(1).max())

    rng = np.random.default_rng(0)
    randoms = [radius(rows[rng.choice(len(rows), 12, replace=False)]) for _ in range(20)]
    assert radius(features[chosen]) < np.median(randoms)
    # With the budget free, it stops once every visited row's residual variance is small.
    loose = pivoted_inducing_states(counts, features, 10_000, tolerance=1e-2)
    assert len(loose) < len(rows)
    kernel = SquaredExponentialARD(5.0, np.ones(features.shape[1]), 0.0)
    cross = kernel(rows, features[loose])
    explained = (cross * np.linalg.solve(kernel(features[loose], features[loose]), cross.T).T)
    assert np.all(5.0 - explained.sum(axis=1) <= 1e-2 * 5.0 + 1e-9)


def test_auto_stays_distinct_within_the_budget_and_pivots_past_it(monkeypatch) -> None:
    world = ObjectWorld.generate(10, 2, 2)
    features = _rounded(world)
    counts = _counts(world)
    n_rows = len(_visited_rows(counts, features))
    monkeypatch.setattr(inducing_module, "DISTINCT_ROWS_FROM", 5)
    within = fit("lirl", world.mdp, features, counts, restarts=1, inducing_budget=n_rows)
    distinct = fit("lirl", world.mdp, features, counts, restarts=1, inducing_rows="distinct")
    assert within.info["inducing_rows"] == "distinct"
    np.testing.assert_array_equal(within.reward, distinct.reward)  # nothing changed there
    past = fit("lirl", world.mdp, features, counts, restarts=1, inducing_budget=n_rows - 1)
    assert past.info["inducing_rows"] == "pivoted"
    assert past.info["inducing_points"] <= n_rows - 1
    with pytest.raises(ValueError, match="inducing_budget"):
        fit("lirl", world.mdp, features, counts, inducing_budget=0)


def test_pivoting_at_fitted_hyperparameters_adds_rows_and_keeps_the_reward() -> None:
    world = generate_map(20, 20, 3, kind="terrain")
    counts = _counts(world, positive=21, negative=0)
    features = world.feature_matrix
    first = pivoted_inducing_states(counts, features, 512, 1e-3)
    objective = LIRLObjective(world.mdp, features, counts, first, 1.0)
    rng = np.random.default_rng(0)
    sizes = []
    for lam in (1.0, 3.0, 10.0):  # shorter length scales than the initial kernel's
        theta = np.r_[np.log(5.0), np.full(features.shape[1], np.log(lam))]
        params = np.r_[rng.normal(size=len(first)), theta]
        moved, start = repivot(objective, params, counts, PIVOTING)
        inducing = moved.inducing_states
        expected = pivoted_inducing_states(counts, features, 512, 1e-3, first, theta)
        np.testing.assert_array_equal(inducing, expected)
        assert set(first) <= set(inducing)
        old = LIRLModel(first, features[first], np.ones(len(first)), params[: len(first)], theta)
        new = LIRLModel(inducing, features[inducing], np.ones(len(inducing)),
                        start[: len(inducing)], theta)
        np.testing.assert_allclose(new.predict(features), old.predict(features), atol=1e-10)
        np.testing.assert_array_equal(start[len(inducing) :], theta)
        assert moved.solvers is objective.solvers
        sizes.append(len(inducing))
    assert sizes[0] == len(first) and sizes[0] < sizes[1] < sizes[2]


def test_a_pivoted_fit_with_restarts_ends_on_rows_pivoted_at_its_hyperparameters() -> None:
    world = generate_map(20, 20, 3, kind="terrain")
    counts = _counts(world, positive=21, negative=9)
    features = world.feature_matrix
    result = fit("lirl", world.mdp, features, counts, inducing_rows="pivoted", restarts=2)
    first = pivoted_inducing_states(counts, features)
    chosen = result.model.inducing_states
    assert set(first) < set(chosen)  # more rows than the initial kernel's selection
    assert result.info["inducing_points"] == len(chosen)


@pytest.mark.parametrize("blocked", [False, True])
def test_objective_gradient_with_pivoted_inducing_rows_matches_finite_differences(
    monkeypatch, blocked: bool
) -> None:
    world = ObjectWorld.generate(8, 2, 3)
    features = world.features("continuous")
    counts = _counts(world, positive=6, negative=4)
    inducing = pivoted_inducing_states(counts, features, 9, tolerance=0.0)
    assert len(inducing) == 9
    objective = LIRLObjective(world.mdp, features, counts, inducing, 1.0, solver_tol=1e-12)
    if blocked:  # rows x inducing above the limit: the kernel in row blocks
        monkeypatch.setattr(linalg, "DENSE_ENTRIES", 5 * len(inducing))
    rng = np.random.default_rng(0)
    params = np.concatenate(
        [rng.normal(size=len(inducing)), [np.log(2.0)], rng.normal(-1.0, 0.5, features.shape[1])]
    )
    _, gradient, _ = objective.evaluate(params)
    assert_gradient(lambda x: objective.evaluate(x)[0], gradient, params)


@pytest.mark.parametrize("learned_level", [False, True])
def test_blocked_objective_is_the_dense_one(monkeypatch, learned_level: bool) -> None:
    world = ObjectWorld.generate(10, 2, 6)
    features = _rounded(world)
    counts = _counts(world)
    inducing = np.sort(np.r_[select_inducing_states(counts, features, np.random.default_rng(0))])
    objective = LIRLObjective(world.mdp, features, counts, inducing, 1.0, solver_tol=1e-12,
                              learned_level=learned_level)
    params = objective.initial_params(np.random.default_rng(1).normal(size=len(inducing)))
    dense = objective.evaluate(params)
    monkeypatch.setattr(linalg, "DENSE_ENTRIES", 3 * len(objective.inducing_distinct))
    blocked = objective.evaluate(params)
    assert blocked[0] == pytest.approx(dense[0], rel=1e-12)
    np.testing.assert_allclose(blocked[1], dense[1], rtol=1e-9, atol=1e-9)
    monkeypatch.setattr(objective_module, "_KEPT_ENTRIES", 0)  # blocks formed again, not kept
    formed_again = objective.evaluate(params)  # the soft solves start warm: to rounding
    assert formed_again[0] == pytest.approx(blocked[0], rel=1e-14)
    np.testing.assert_allclose(formed_again[1], blocked[1], rtol=1e-10, atol=1e-12)


def test_small_map_fit_with_pivoted_rows_beats_the_zero_reward_and_refits_warm(monkeypatch) -> None:
    world = generate_map(20, 20, 3, kind="terrain")
    start = np.where(world.blocked, 0.0, 1.0)
    start /= start.sum()
    demos = sample_demonstrations(world.mdp, world.true_reward, 21, 20, 1.0, rng=1, start=start)
    demos += sample_demonstrations(world.mdp, world.true_reward, 9, 20, -1.0, rng=2, start=start)
    counts = DemonstrationCounts.from_demonstrations(demos, world.n_states, 5, world.mdp.discount)
    features = world.feature_matrix
    options = {"inducing_rows": "pivoted", "inducing_budget": 24, "restarts": 1}
    result = fit("lirl", world.mdp, features, counts, **options)
    assert result.info["inducing_rows"] == "pivoted"
    assert result.info["inducing_points"] <= 24
    learned = evd(world.mdp, world.true_reward, result.reward, start=start)
    zero = evd(world.mdp, world.true_reward, np.zeros(world.n_states), start=start)
    assert learned < 0.5 * zero
    more = counts.copy()
    for demo in sample_demonstrations(world.mdp, world.true_reward, 6, 20, 1.0, rng=5,
                                      start=start):
        more.add(demo)
    warm, first_reward = _refit_recording_first_reward(
        monkeypatch, world, features, more, result, **options)
    # It starts at the last fit's reward exactly, on a larger set of inducing rows.
    np.testing.assert_allclose(first_reward, result.model.predict(features), atol=1e-9)
    assert set(result.model.inducing_states) <= set(warm.model.inducing_states)
    assert len(np.unique(features[warm.model.inducing_states], axis=0)) == warm.info[
        "inducing_points"
    ]


def test_a_warm_refit_starts_its_soft_solves_at_the_last_fits_values(monkeypatch) -> None:
    world = ObjectWorld.generate(10, 2, 4)
    features = world.features("continuous")
    counts = _counts(world)
    first = fit("lirl", world.mdp, features, counts, scheme="single")
    values = first.model.soft_values
    assert set(values) == {1.0, -1.0}
    for level in (1.0, -1.0):  # each group's reward is the model's at its leverage
        exact = world.mdp.solve_soft(first.model.predict(features, level), tol=1e-10).v
        np.testing.assert_allclose(values[level], exact, atol=1e-4)
    starts = []
    solve = WarmSoftSolver.solve

    def recording(self, reward):
        starts.append(None if self.v is None else self.v.copy())
        return solve(self, reward)

    monkeypatch.setattr(WarmSoftSolver, "solve", recording)
    more = counts.copy()
    for demo in sample_demonstrations(world.mdp, world.true_reward, 2, 8, 1.0, rng=9):
        more.add(demo)
    warm = fit("lirl", world.mdp, features, more, init=first, scheme="single")
    assert warm.info["warm_start"]
    np.testing.assert_array_equal(starts[0], values[1.0])  # group order: +1 then -1
    np.testing.assert_array_equal(starts[1], values[-1.0])


def _exact_and_collapsed(world: ObjectWorld, features: np.ndarray, counts):
    """The exact model's objective (every visited state inducing) and the collapsed one (one
    state per visited row, with the row's number of visited states as its multiplicity)."""
    visited = np.flatnonzero(counts.state_action.sum(axis=(0, 2)))
    exact = LIRLObjective(world.mdp, features, counts, visited, 1.0, solver_tol=1e-12)
    rows = distinct_rows_of(visited, features)
    multiplicity = visited_multiplicity(rows, counts, features)
    collapsed = LIRLObjective(world.mdp, features, counts, rows, 1.0, solver_tol=1e-12,
                              inducing_multiplicity=multiplicity)
    assert multiplicity.sum() == len(visited) and multiplicity.max() > 1
    # Which collapsed row each exact inducing state falls on.
    row_of = unique_rows(features)[2]
    position = np.searchsorted(row_of[rows], row_of[visited], sorter=np.argsort(row_of[rows]))
    position = np.argsort(row_of[rows])[position]
    return exact, collapsed, position


def test_collapsed_duplicates_are_the_exact_model() -> None:
    """At u = F a (equal outputs on each row: the exact model's optimum has them), the
    collapsed objective's value and gradients are the exact model's, dJ/da = F^T dJ/du."""
    world = ObjectWorld.generate(10, 2, 6)
    features = _coarse(world)
    counts = _counts(world, positive=10, negative=5)
    exact, collapsed, position = _exact_and_collapsed(world, features, counts)
    rng = np.random.default_rng(4)
    a = rng.normal(size=collapsed.n_inducing)
    theta = np.concatenate([[np.log(3.0)], rng.normal(-0.5, 0.4, features.shape[1])])
    value, gradient, parts = collapsed.evaluate(np.concatenate([a, theta]))
    value_exact, gradient_exact, parts_exact = exact.evaluate(np.concatenate([a[position], theta]))
    assert value == pytest.approx(value_exact, rel=1e-10)
    for name in ("likelihood", "gp", "prior"):
        assert parts[name] == pytest.approx(parts_exact[name], rel=1e-9), name
    m = collapsed.n_inducing
    folded = np.bincount(position, weights=gradient_exact[: exact.n_inducing], minlength=m)
    np.testing.assert_allclose(gradient[:m], folded, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(gradient[m:], gradient_exact[exact.n_inducing :], rtol=1e-7,
                               atol=1e-8)
    # And the reward is the exact model's.
    model = LIRLModel(collapsed.inducing_states, features[collapsed.inducing_states],
                      np.ones(m), a, theta, inducing_multiplicity=collapsed.multiplicity)
    model_exact = LIRLModel(exact.inducing_states, features[exact.inducing_states],
                            np.ones(exact.n_inducing), a[position], theta)
    np.testing.assert_allclose(model.predict(features), model_exact.predict(features),
                               rtol=1e-8, atol=1e-10)


def test_collapsed_objective_gradient_matches_finite_differences(monkeypatch) -> None:
    world = ObjectWorld.generate(8, 2, 3)
    features = _coarse(world)
    counts = _counts(world, positive=8, negative=4)
    _, collapsed, _ = _exact_and_collapsed(world, features, counts)
    rng = np.random.default_rng(5)
    params = np.concatenate([rng.normal(size=collapsed.n_inducing), [np.log(2.0)],
                             rng.normal(-1.0, 0.5, features.shape[1])])
    dense_value, gradient, _ = collapsed.evaluate(params)
    assert_gradient(lambda x: collapsed.evaluate(x)[0], gradient, params)
    monkeypatch.setattr(linalg, "DENSE_ENTRIES", 3 * len(collapsed.inducing_distinct))
    blocked_value, blocked, _ = collapsed.evaluate(params)
    assert blocked_value == pytest.approx(dense_value, rel=1e-12)
    np.testing.assert_allclose(blocked, gradient, rtol=1e-9, atol=1e-9)


def test_a_collapsed_model_saves_and_loads_with_its_multiplicities(tmp_path) -> None:
    from lirl_ros.core.online.storage import load_fit, save_fit

    world = ObjectWorld.generate(10, 2, 6)
    features = _coarse(world)
    counts = _counts(world, positive=10, negative=5)
    result = fit("lirl", world.mdp, features, counts, inducing_rows="distinct", restarts=1)
    multiplicity = result.model.inducing_multiplicity
    assert multiplicity is not None and multiplicity.max() > 1
    assert save_fit(result, tmp_path / "model.npz")
    loaded = load_fit(tmp_path / "model.npz")
    np.testing.assert_array_equal(loaded.model.inducing_multiplicity, multiplicity)
    np.testing.assert_allclose(loaded.model.predict(features), result.reward, rtol=1e-12,
                               atol=1e-12)
    # A damaged or hostile file: multiplicities NaN, below 1, infinite or of the wrong length.
    from lirl_ros.core.io.files import FileFormatError

    with np.load(tmp_path / "model.npz") as data:
        arrays = {name: data[name] for name in data.files}
    for bad in (np.full_like(multiplicity, np.nan), np.zeros_like(multiplicity),
                np.full_like(multiplicity, np.inf), multiplicity[:-1]):
        np.savez(tmp_path / "bad.npz", **{**arrays, "inducing_multiplicity": bad})
        with pytest.raises(FileFormatError, match=r"bad\.npz.*inducing_multiplicity"):
            load_fit(tmp_path / "bad.npz")


def test_repivoting_a_collapsed_objective_keeps_the_reward() -> None:
    """With multiplicities (visited rows left out counted on their nearest pivot), the moved
    outputs give the restarts' reward exactly, under the new rows' multiplicities."""
    world = generate_map(20, 20, 3, kind="terrain")
    counts = _counts(world, positive=21, negative=0)
    features = world.feature_matrix
    first = pivoted_inducing_states(counts, features, 512, 1e-3)
    multiplicity = visited_multiplicity(first, counts, features)
    visited = np.count_nonzero(counts.state_action.sum(axis=(0, 2)))
    assert multiplicity.sum() == visited and multiplicity.max() > 1  # every visited state counted
    objective = LIRLObjective(world.mdp, features, counts, first, 1.0,
                              inducing_multiplicity=multiplicity)
    theta = np.r_[np.log(5.0), np.full(features.shape[1], np.log(10.0))]
    params = np.r_[np.random.default_rng(1).normal(size=len(first)), theta]
    moved, start = repivot(objective, params, counts, PIVOTING)
    inducing = moved.inducing_states
    assert len(inducing) > len(first) and moved.multiplicity is not None
    assert moved.multiplicity.sum() == visited
    old = LIRLModel(first, features[first], np.ones(len(first)), params[: len(first)], theta,
                    inducing_multiplicity=multiplicity)
    new = LIRLModel(inducing, features[inducing], np.ones(len(inducing)), start[: len(inducing)],
                    theta, inducing_multiplicity=moved.multiplicity)
    np.testing.assert_allclose(new.predict(features), old.predict(features), atol=1e-10)


def _refit_recording_first_reward(monkeypatch, world, features, counts, init, **options):
    """A warm refit, and the reward of its first soft-Bellman solve (where it started)."""
    rewards = []
    solve = WarmSoftSolver.solve

    def recording(self, reward):
        rewards.append(reward.copy())
        return solve(self, reward)

    monkeypatch.setattr(WarmSoftSolver, "solve", recording)
    warm = fit("lirl", world.mdp, features, counts, init=init, **options)
    return warm, rewards[0]


def test_pivoting_keeps_forced_rows_the_others_already_explain() -> None:
    """A warm refit forces its old rows; at the new kernel two of them can be one row to
    rounding. The second is kept and the pivoting goes on exactly as without it (it used to
    divide by a rounding-level residual and stop, or turn NaN)."""
    rng = np.random.default_rng(0)
    rows = rng.normal(size=(40, 3))
    kernel = SquaredExponentialARD(5.0, np.array([2.0, 1.0, 0.5]), 0.0)
    twin = np.vstack([rows[:1], rows[:1] + [1e-9, 0.0, 0.0], rows[1:]])  # rows 0 and 1 alike
    with np.errstate(all="raise"):
        picked = pivoted_cholesky(twin, kernel, 20, 1e-3, forced=2)
    alone = pivoted_cholesky(rows, kernel, 19, 1e-3, forced=1)
    assert list(picked[:2]) == [0, 1] and len(picked) == 20
    np.testing.assert_array_equal(picked[2:] - 1, alone[1:])


def test_collapsed_restarts_start_where_the_exact_models_do() -> None:
    """A restart of the exact model draws u ~ U(0, 1) for each of a row's n states; on the
    rows that start is the mean of n draws. Without multiplicities: the toolkit's draw."""
    plain = restart_outputs(np.random.default_rng(3), None, 5)
    np.testing.assert_array_equal(plain, np.random.default_rng(3).uniform(0.0, 1.0, 5))
    multiplicity = np.array([1.0, 2.0, 400.0])
    collapsed = restart_outputs(np.random.default_rng(3), multiplicity, 3)
    draws = np.random.default_rng(3).uniform(0.0, 1.0, 403)
    np.testing.assert_allclose(collapsed, [draws[0], draws[1:3].mean(), draws[3:].mean()])
    assert abs(collapsed[2] - 0.5) < 4 * np.sqrt(1 / (12 * 400))  # a mean of 400 is near 1/2
