"""The MDP engine against a plain dense reference implementation on small random MDPs."""

from __future__ import annotations

import numpy as np
import pytest

import lirl_ros.core.engine.mdp as mdp_module
from lirl_ros.core.engine.mdp import MDP, BandedLU, PermutedLU, WarmSoftSolver

MEASURED_CROSSOVER = mdp_module.BANDED_MAX_BANDWIDTH


@pytest.fixture(autouse=True, params=["band", "sparse"])
def layout(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Every test here runs on both system layouts: band LU (narrow MDPs) and SuperLU."""
    limit = 10**9 if request.param == "band" else -1
    monkeypatch.setattr(mdp_module, "BANDED_MAX_BANDWIDTH", limit)
    return request.param


def random_mdp(seed: int, n_states: int = 12, n_actions: int = 3, k: int = 4) -> MDP:
    rng = np.random.default_rng(seed)
    successors = rng.integers(0, n_states, size=(n_states, n_actions, k))
    probabilities = rng.dirichlet(np.ones(k), size=(n_states, n_actions))
    return MDP(successors, probabilities, 0.85)


def dense_transitions(mdp: MDP) -> np.ndarray:
    """T[s, a, s'] by explicit loops: the reference everything else is checked against."""
    dense = np.zeros((mdp.n_states, mdp.n_actions, mdp.n_states))
    for s in range(mdp.n_states):
        for a in range(mdp.n_actions):
            for k in range(mdp.successors.shape[2]):
                dense[s, a, mdp.successors[s, a, k]] += mdp.probabilities[s, a, k]
    return dense


def reference_soft(mdp: MDP, reward: np.ndarray, sweeps: int = 3000) -> np.ndarray:
    dense = dense_transitions(mdp)
    v = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        q = reward[:, None] + mdp.discount * np.einsum("sat,t->sa", dense, v)
        v = np.log(np.exp(q).sum(axis=1))
    return v


def reference_hard(mdp: MDP, reward: np.ndarray, sweeps: int = 3000) -> np.ndarray:
    dense = dense_transitions(mdp)
    v = np.zeros(mdp.n_states)
    for _ in range(sweeps):
        v = (reward[:, None] + mdp.discount * np.einsum("sat,t->sa", dense, v)).max(axis=1)
    return v


@pytest.mark.parametrize("seed", range(5))
def test_soft_solvers_match_dense_reference(seed: int) -> None:
    mdp = random_mdp(seed)
    reward = np.random.default_rng(100 + seed).normal(size=mdp.n_states)
    expected = reference_soft(mdp, reward)
    for method in ("iterate", "newton"):
        solution = mdp.solve_soft(reward, tol=1e-12, method=method)
        np.testing.assert_allclose(solution.v, expected, atol=1e-9)
        np.testing.assert_allclose(solution.policy.sum(axis=1), 1.0, atol=1e-12)
    warm = WarmSoftSolver(mdp, tol=1e-12)
    for scale in (1.0, 1.1, 0.7):  # a sequence of nearby rewards, like an optimiser's iterates
        np.testing.assert_allclose(
            warm.solve(scale * reward).v, reference_soft(mdp, scale * reward), atol=1e-9
        )


@pytest.mark.parametrize("seed", range(5))
def test_hard_solver_matches_dense_reference(seed: int) -> None:
    mdp = random_mdp(seed)
    reward = np.random.default_rng(200 + seed).normal(size=mdp.n_states)
    solution = mdp.solve_hard(reward)
    np.testing.assert_allclose(solution.v, reference_hard(mdp, reward), atol=1e-9)
    greedy = np.argmax(solution.q, axis=1)
    np.testing.assert_array_equal(solution.actions, greedy)


@pytest.mark.parametrize("seed", range(3))
def test_occupancy_is_the_exact_linear_solve(seed: int) -> None:
    mdp = random_mdp(seed)
    rng = np.random.default_rng(300 + seed)
    policy = rng.dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    start = rng.random(mdp.n_states)
    p_pi = np.einsum("sa,sat->st", policy, dense_transitions(mdp))
    expected = np.linalg.solve(np.eye(mdp.n_states) - mdp.discount * p_pi.T, start)
    np.testing.assert_allclose(mdp.occupancy(policy, start), expected, atol=1e-12)
    system = np.eye(mdp.n_states) - mdp.discount * p_pi.T
    np.testing.assert_allclose(mdp.apply_system(policy, start), system @ start, atol=1e-12)
    # The fixed-order LU solves with the system itself, both ways.
    solver = mdp.occupancy_solver(policy)
    np.testing.assert_allclose(solver.solve(start), np.linalg.solve(system, start), atol=1e-12)
    np.testing.assert_allclose(
        solver.solve(start, "T"), np.linalg.solve(system.T, start), atol=1e-12
    )
    warm = WarmSoftSolver(mdp)
    warm.solve(rng.normal(size=mdp.n_states))  # leaves a factor of another policy cached
    np.testing.assert_allclose(warm.occupancy(policy, start), expected, atol=1e-10)
    # The value of a policy is the occupancy-weighted reward.
    reward = rng.normal(size=mdp.n_states)
    values = np.linalg.solve(np.eye(mdp.n_states) - mdp.discount * p_pi, reward)
    np.testing.assert_allclose(
        mdp.value(policy, reward, start / start.sum()), values @ (start / start.sum())
    )


@pytest.mark.parametrize("seed", range(3))
def test_warm_occupancy_follows_nearby_policies_and_new_starts(seed: int) -> None:
    """The previous occupancy seeds the next refinement; answers stay the exact solves."""
    mdp = random_mdp(seed)
    rng = np.random.default_rng(400 + seed)
    reward = rng.normal(size=mdp.n_states)
    starts = [rng.random(mdp.n_states), rng.random(mdp.n_states)]
    warm = WarmSoftSolver(mdp, tol=1e-10)
    for scale, start in ((1.0, starts[0]), (1.05, starts[0]), (0.9, starts[1]), (1.2, starts[0])):
        policy = warm.solve(scale * reward).policy
        p_pi = np.einsum("sa,sat->st", policy, dense_transitions(mdp))
        expected = np.linalg.solve(np.eye(mdp.n_states) - mdp.discount * p_pi.T, start)
        np.testing.assert_allclose(warm.occupancy(policy, start), expected, rtol=1e-10)
    # Asked again at the same policy and start, the kept answer needs no triangular solve; the
    # caller gets its own array.
    first = warm.occupancy(policy, starts[0])
    factor = warm._factor
    solves = []
    original = factor.solve
    factor.solve = lambda *args: solves.append(args) or original(*args)
    again = warm.occupancy(policy, starts[0])
    assert solves == [] and again is not first
    np.testing.assert_array_equal(again, first)


def test_warm_solver_recovers_after_a_huge_reward() -> None:
    """A line search may try a reward far out of scale; the next solves must still converge.

    Chord steps after each Newton step used to undo it here: the solver cycled to its
    iteration limit on every later reward.
    """
    from lirl_ros.core import ObjectWorld

    world = ObjectWorld.generate(16, 2, 0)
    mdp = world.mdp
    reward = world.true_reward
    warm = WarmSoftSolver(mdp, tol=1e-8)
    huge = warm.solve(1e4 * (reward - reward.min() + 1.0))
    assert huge.iterations < warm.max_iterations
    for _ in range(2):
        solution = warm.solve(reward)
        assert solution.iterations < warm.max_iterations
        np.testing.assert_allclose(solution.v, mdp.solve_soft(reward, tol=1e-10).v, atol=1e-7)


@pytest.mark.parametrize("seed", range(3))
def test_layout_and_order(layout: str, seed: int) -> None:
    """The chosen factorisation, and a band LU in a non-natural (reverse Cuthill-McKee) order."""
    mdp = random_mdp(seed, n_states=30, n_actions=2, k=2)
    policy = np.random.default_rng(seed).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    solver = mdp.occupancy_solver(policy)
    assert isinstance(solver, BandedLU if layout == "band" else PermutedLU)
    p_pi = np.einsum("sa,sat->st", policy, dense_transitions(mdp))
    system = np.eye(mdp.n_states) - mdp.discount * p_pi.T
    rhs = np.random.default_rng(50 + seed).random((mdp.n_states, 3))
    for b in (rhs, rhs[:, 0]):  # several right-hand sides (gbtrs) and one (two tbsv)
        np.testing.assert_allclose(solver.solve(b), np.linalg.solve(system, b), atol=1e-12)
        np.testing.assert_allclose(solver.solve(b, "T"), np.linalg.solve(system.T, b), atol=1e-12)
    if layout == "band":
        assert mdp._system.order is not None  # reverse Cuthill-McKee, not the natural order
        assert solver._triangles is not None  # no row swaps: the triangular fast path


@pytest.mark.parametrize("layout", ["band"], indirect=True)  # sets the limit itself: once
def test_grid_layouts_follow_the_bandwidth(layout: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Objectworld grids: band storage up to the measured crossover, SuperLU beyond it."""
    from lirl_ros.core import ObjectWorld

    monkeypatch.setattr(mdp_module, "BANDED_MAX_BANDWIDTH", MEASURED_CROSSOVER)
    limit = MEASURED_CROSSOVER
    for size, kind in ((8, BandedLU), (limit, BandedLU), (limit + 1, PermutedLU)):
        mdp = ObjectWorld.generate(size, 2, 0).mdp
        uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
        assert isinstance(mdp.occupancy_solver(uniform), kind), size


@pytest.mark.parametrize("layout", ["sparse"], indirect=True)
def test_nested_dissection_orders_every_state_and_splits_a_grid(layout: str) -> None:
    """A permutation of all states; on a grid the separator comes last and the two sides
    before it share no edge; the layout keeps the order with less fill."""
    import scipy.sparse as sp

    from lirl_ros.core.worlds.objectworld import _grid_mdp

    mdp = _grid_mdp(40, 0.7, 0.9)
    n = mdp.n_states
    rows = np.repeat(np.arange(n), mdp.successors.shape[1] * mdp.successors.shape[2])
    pattern = sp.csr_matrix((np.ones(rows.size), (rows, mdp.successors.ravel())), shape=(n, n))
    pattern = (pattern + pattern.T).tocsr()
    order = mdp_module.nested_dissection_order(pattern, leaf=16)
    np.testing.assert_array_equal(np.sort(order), np.arange(n))
    # The top separator: a cut of at most a grid side (40) that disconnects the rest.
    from scipy.sparse.csgraph import connected_components

    for cut in range(20, 90):
        rest = order[: n - cut]
        parts, _ = connected_components(pattern[rest][:, rest], directed=False)
        if parts > 1:
            break
    assert parts > 1 and cut <= 41, cut
    # Disconnected graphs: each component dissected on its own, every state placed once.
    double = sp.block_diag([pattern, pattern, sp.csr_matrix((3, 3))]).tocsr()
    order = mdp_module.nested_dissection_order(double, leaf=16)
    np.testing.assert_array_equal(np.sort(order), np.arange(2 * n + 3))
    # The layout's fill is the lesser of the two candidates'.
    layout_fill = mdp._system.fill(np.full((n, 5), 0.2), mdp.probabilities)
    assert layout_fill <= _colamd_fill(mdp)


def _colamd_fill(mdp: MDP) -> int:
    """Fill of SuperLU's COLAMD ordering of the uniform policy's system."""
    import scipy.sparse.linalg as spla

    layout = mdp._system
    inverse = np.argsort(layout.order)
    uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    matrix = layout.assemble(uniform, mdp.probabilities, 0.5)[inverse][:, inverse].tocsc()
    lu = spla.splu(matrix, permc_spec="COLAMD")
    return int(lu.L.nnz + lu.U.nnz)


def test_bad_transitions_are_rejected() -> None:
    good = random_mdp(0)
    with pytest.raises(ValueError, match="sum to 1"):
        MDP(good.successors, good.probabilities * 0.5, 0.9)
    with pytest.raises(ValueError, match="indices"):
        MDP(good.successors + 100, good.probabilities, 0.9)
    with pytest.raises(ValueError, match="discount"):
        MDP(good.successors, good.probabilities, 1.0)
