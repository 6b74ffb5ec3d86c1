"""Engine micro-benchmarks behind docs/lirl.md "What makes it fast", items 5, 6 and 8.

Run: .venv/bin/python bench/bench_engine.py

Prints, all measured in this run on a 32x32 objectworld (C = 2):
1. a sparse LU of I - gamma P_pi^T ordered afresh (SuperLU's MMD on A^T + A) against the
   fixed per-MDP order that PermutedLU uses (factorisation and triangular solve, ms);
2. the row logsumexp of an S x 5 array: numpy's axis-1 reductions against the engine's;
3. K^-1 and K^-3 from a Cholesky factor: two matrix products against trtri/lauum/trmm/syrk,
   at m = 290 and 940 inducing points (the engine switches at 512).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # no DDS here; project rule

import numpy as np  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from lirl_ros.core import (
    ObjectWorld,  # noqa: E402
    lirl,  # noqa: E402
)
from lirl_ros.core.mdp import logsumexp_rows  # noqa: E402


def ms(fn: Callable[[], object], seconds: float = 0.5) -> float:
    """Median milliseconds of fn over about `seconds` of repeats (after one warm-up call)."""
    fn()
    times: list[float] = []
    budget = time.perf_counter() + seconds
    while time.perf_counter() < budget or len(times) < 5:
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return 1e3 * float(np.median(times))


def interleaved(first: Callable[[], object], second: Callable[[], object], n: int) -> tuple:
    """Median milliseconds of two calls timed alternately (a shared machine drifts)."""
    times = np.zeros((n, 2))
    for i in range(n):
        for j, fn in enumerate((first, second)):
            started = time.perf_counter()
            fn()
            times[i, j] = time.perf_counter() - started
    return tuple(1e3 * np.median(times, axis=0))


def factorisations(world: ObjectWorld) -> None:
    mdp = world.mdp
    policy = np.random.default_rng(0).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    permuted = mdp._system.assemble(policy, mdp.probabilities, mdp.discount)
    order = mdp._system.order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(rank))
    matrix = permuted[rank][:, rank].tocsc()  # I - gamma P_pi^T in state order
    fresh = spla.splu(matrix, permc_spec="MMD_AT_PLUS_A")
    fixed = mdp.occupancy_solver(policy)
    b = np.random.default_rng(1).random(mdp.n_states)
    np.testing.assert_allclose(fixed.solve(b), fresh.solve(b), rtol=1e-10)
    print("== sparse LU of I - gamma P_pi^T (32x32, 1024 states), timed alternately ==")
    afresh, natural = interleaved(
        lambda: spla.splu(matrix, permc_spec="MMD_AT_PLUS_A"),
        lambda: spla.splu(permuted, permc_spec="NATURAL"),
        2000,
    )
    _, engine = interleaved(lambda: None, lambda: mdp.occupancy_solver(policy), 2000)
    solve_fresh, solve_fixed = interleaved(lambda: fresh.solve(b), lambda: fixed.solve(b), 5000)
    print(f"factorise: ordered afresh (MMD) {afresh:.3f} ms, fixed order {natural:.3f} ms "
          f"({engine:.3f} ms with the assembly, MDP.occupancy_solver); fill "
          f"{fresh.L.nnz + fresh.U.nnz} and {fixed._lu.L.nnz + fixed._lu.U.nnz}")
    print(f"solve: {solve_fresh:.4f} ms against {solve_fixed:.4f} ms (with the permutation)")


def logsumexp(world: ObjectWorld) -> None:
    q = np.random.default_rng(2).normal(size=(world.n_states, 5))

    def numpy_rows() -> np.ndarray:
        peak = q.max(axis=1)
        return peak + np.log(np.exp(q - peak[:, None]).sum(axis=1))

    np.testing.assert_allclose(logsumexp_rows(q), numpy_rows(), rtol=1e-14)
    print("\n== row logsumexp of a 1024 x 5 array ==")
    reductions, peak = 1e3 * ms(numpy_rows), 1e3 * ms(lambda: q.max(axis=1))
    engine = 1e3 * ms(lambda: logsumexp_rows(q))
    print(f"axis-1 reductions: {reductions:.1f} us (the max alone {peak:.1f} us); "
          f"engine: {engine:.1f} us")


def inverse_powers_at(m: int, rng: np.random.Generator) -> None:
    half = rng.normal(size=(m, m))
    chol = np.linalg.cholesky(half @ half.T + m * np.eye(m))

    def products() -> np.ndarray:
        inverse = sla.cho_solve((chol, True), np.eye(m))
        return (inverse @ inverse) @ inverse

    def triangular() -> tuple[np.ndarray, np.ndarray]:
        saved = lirl._TRIANGULAR_POWERS_FROM
        lirl._TRIANGULAR_POWERS_FROM = 0
        try:
            return lirl.inverse_powers(chol)
        finally:
            lirl._TRIANGULAR_POWERS_FROM = saved

    np.testing.assert_allclose(triangular()[1], products(), rtol=1e-7, atol=1e-18)
    engine = ms(lambda: lirl.inverse_powers(chol), 1.0)
    print(f"m = {m}: solve against I + two products {ms(products, 1.0):.1f} ms; "
          f"trtri/lauum/trmm/syrk {ms(triangular, 1.0):.1f} ms; "
          f"engine (switch at {lirl._TRIANGULAR_POWERS_FROM}) {engine:.1f} ms")


def main() -> None:
    world = ObjectWorld.generate(32, 2, 0)
    factorisations(world)
    logsumexp(world)
    print("\n== K^-1 and K^-3 from the Cholesky factor ==")
    rng = np.random.default_rng(3)
    for m in (290, 940):
        inverse_powers_at(m, rng)


if __name__ == "__main__":
    main()
