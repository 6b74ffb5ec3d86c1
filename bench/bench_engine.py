"""Engine micro-benchmarks behind docs/lirl.md "Band LU", "Sparse LU order and nested dissection",
"Row logsumexp" and "GP algebra" (the runs: docs/journal/, the speed rounds).

Run: .venv/bin/python bench/bench_engine.py

Prints, all measured in this run on objectworlds (C = 2):
0. the band LU (LAPACK gbtrf + BLAS tbsv, BandedLU) against SuperLU (PermutedLU) on n x n grids,
   n = 16..64: factorisation with assembly, a transposed and a plain triangular solve, and one
   factorisation plus 8 solves (about what an optimiser's evaluation asks of each group), ms;
   the engine uses the band up to a bandwidth of BANDED_MAX_BANDWIDTH;
1. on 32x32, a sparse LU of I - gamma P_pi^T ordered afresh (SuperLU's MMD on A^T + A) against
   the fixed per-MDP order that PermutedLU uses (factorisation and triangular solve, ms);
2. the row logsumexp of an S x 5 array: numpy's axis-1 reductions against the engine's;
3. K^-1 and K^-3 from a Cholesky factor: two matrix products against trtri/lauum/trmm/syrk,
   at m = 290 and 940 inducing points (the engine switches at 512);
4. the sparse path's two fill-reducing orders, COLAMD against nested dissection, on the 64 x 64
   and 128 x 128 objectworlds and 200 x 200 generated maps: fill, factorisation and triangular
   solve (timed alternately), the ordering's time and which one the engine keeps; and the
   whole world (MDP and layout included) build times (docs/maps.md, 'Build time').
   --quick: section 4 only.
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
    ObjectWorld,  # noqa: E402  # noqa: E402
)
from lirl_ros.core.algorithms.lirl import linalg as lirl
from lirl_ros.core.engine import mdp as engine  # noqa: E402
from lirl_ros.core.engine.mdp import logsumexp_rows  # noqa: E402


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


def band_against_sparse() -> None:
    print("== band LU against SuperLU for I - gamma P_pi^T on n x n grids, timed alternately ==")
    print(f"{'n':>4}{'S':>6}  {'factor band / sparse':>21}  {'solve T':>15}  {'solve N':>15}"
          f"  {'factor + 8 solves':>18}  engine")
    for n in (16, 24, 32, 48, 64):
        band_row(n)
    print(f"(band used up to bandwidth {engine.BANDED_MAX_BANDWIDTH}; a grid's bandwidth is n)")
    mdp = ObjectWorld.generate(32, 2, 0).mdp
    policy = np.random.default_rng(0).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    lu = mdp.occupancy_solver(policy)
    b = np.random.default_rng(1).random(mdp.n_states)

    def gbtrs(trans: int) -> np.ndarray:
        return sla.lapack.dgbtrs(lu._lu, lu.lower, lu.upper, b, lu._pivots, trans=trans)[0]

    np.testing.assert_allclose(lu.solve(b, "T"), gbtrs(1), rtol=1e-12)
    fast_t, plain_t = interleaved(lambda: lu.solve(b, "T"), lambda: gbtrs(1), 5000)
    fast_n, plain_n = interleaved(lambda: lu.solve(b), lambda: gbtrs(0), 5000)
    print(f"32x32 band solves, two tbsv (BandedLU) against gbtrs: transposed {fast_t:.4f} / "
          f"{plain_t:.4f} ms, plain {fast_n:.4f} / {plain_n:.4f} ms\n")


def band_row(n: int) -> None:
    mdp = ObjectWorld.generate(n, 2, 0).mdp
    policy = np.random.default_rng(n).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    args = (policy, mdp.probabilities, mdp.discount)
    order = np.arange(mdp.n_states)
    band = engine._BandLayout.build(
        mdp.successors, order, *engine._bandwidths(mdp.successors, order)
    )
    sparse = engine._SparseLayout.build(mdp.successors, mdp.probabilities)
    b = np.random.default_rng(1).random(mdp.n_states)
    band_lu, sparse_lu = band.factor(*args), sparse.factor(*args)
    np.testing.assert_allclose(band_lu.solve(b, "T"), sparse_lu.solve(b, "T"), rtol=1e-9)
    repeats = max(200, 400_000 // mdp.n_states)
    factor = interleaved(lambda: band.factor(*args), lambda: sparse.factor(*args), repeats)
    solve_t = interleaved(
        lambda: band_lu.solve(b, "T"), lambda: sparse_lu.solve(b, "T"), 4 * repeats
    )
    solve_n = interleaved(lambda: band_lu.solve(b), lambda: sparse_lu.solve(b), 4 * repeats)
    per_eval = [factor[i] + 4 * (solve_t[i] + solve_n[i]) for i in range(2)]
    print(f"{n:>4}{mdp.n_states:>6}  {factor[0]:>9.3f} / {factor[1]:<9.3f}"
          f"  {solve_t[0]:.3f} / {solve_t[1]:<7.3f}  {solve_n[0]:.3f} / {solve_n[1]:<7.3f}"
          f"  {per_eval[0]:>7.3f} / {per_eval[1]:<8.3f}  {type(mdp._system).__name__}")


def factorisations(world: ObjectWorld) -> None:
    mdp = world.mdp
    policy = np.random.default_rng(0).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
    layout = engine._SparseLayout.build(mdp.successors, mdp.probabilities)
    permuted = layout.assemble(policy, mdp.probabilities, mdp.discount)
    order = layout.order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(rank))
    matrix = permuted[rank][:, rank].tocsc()  # I - gamma P_pi^T in state order
    fresh = spla.splu(matrix, permc_spec="MMD_AT_PLUS_A")
    fixed = layout.factor(policy, mdp.probabilities, mdp.discount)
    b = np.random.default_rng(1).random(mdp.n_states)
    np.testing.assert_allclose(fixed.solve(b), fresh.solve(b), rtol=1e-10)
    print("== sparse LU of I - gamma P_pi^T (32x32, 1024 states), timed alternately ==")
    afresh, natural = interleaved(
        lambda: spla.splu(matrix, permc_spec="MMD_AT_PLUS_A"),
        lambda: spla.splu(permuted, permc_spec="NATURAL"),
        2000,
    )
    _, assembled = interleaved(
        lambda: None, lambda: layout.factor(policy, mdp.probabilities, mdp.discount), 2000
    )
    solve_fresh, solve_fixed = interleaved(lambda: fresh.solve(b), lambda: fixed.solve(b), 5000)
    print(f"factorise: ordered afresh (MMD) {afresh:.3f} ms, fixed order {natural:.3f} ms "
          f"({assembled:.3f} ms with the assembly); fill "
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


def orderings() -> None:
    from lirl_ros.core.worlds.mapgen import generate_map
    from lirl_ros.core.worlds.mapworld import MapWorld

    print("\n== sparse LU orders: COLAMD against nested dissection, timed alternately ==")
    print(f"{'world':<14}{'states':>7}  {'fill colamd / nd':>19}  {'factor ms':>15}  "
          f"{'solve T ms':>13}  {'nd order s':>10}  {'engine':>7}  {'world s':>8}")
    maps = {kind: generate_map(200, 200, 0, kind) for kind in ("terrain", "rooms")}
    worlds = [("objectworld 64", lambda: ObjectWorld.generate(64, 2, 0).mdp),
              ("objectworld128", lambda: ObjectWorld.generate(128, 2, 0).mdp)]
    worlds += [(f"{kind} 200", lambda w=w: MapWorld(w.geometry, w.occupancy, w.layers).mdp)
               for kind, w in maps.items()]
    for name, make in worlds:
        started = time.perf_counter()
        mdp = make()
        built = time.perf_counter() - started
        layout = mdp._system
        uniform = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
        natural = layout.assemble(uniform, mdp.probabilities, 0.5)
        inverse = np.argsort(layout.order)
        natural = natural[inverse][:, inverse].tocsc()
        started = time.perf_counter()
        dissection = engine.nested_dissection_order((natural + natural.T).tocsr())
        order_s = time.perf_counter() - started
        colamd = spla.splu(natural, permc_spec="COLAMD").perm_c.argsort()
        policy = np.random.default_rng(0).dirichlet(np.ones(mdp.n_actions), size=mdp.n_states)
        system = layout.assemble(policy, mdp.probabilities, mdp.discount)[inverse][:, inverse]
        by_order = [system[o][:, o].tocsc() for o in (colamd, dissection)]
        factors = [spla.splu(matrix, permc_spec="NATURAL") for matrix in by_order]
        fills = [f.L.nnz + f.U.nnz for f in factors]
        b = np.random.default_rng(1).random(mdp.n_states)
        factor = interleaved(*(lambda m=m: spla.splu(m, permc_spec="NATURAL")
                               for m in by_order), 10)
        solve = interleaved(*(lambda f=f, b=b: f.solve(b, trans="T") for f in factors), 40)
        kept = "nd" if np.array_equal(layout.order, dissection) else "colamd"
        print(f"{name:<14}{mdp.n_states:>7}  {fills[0]:>9} / {fills[1]:<8}  "
              f"{factor[0]:>6.1f} / {factor[1]:<6.1f}  {solve[0]:>5.2f} / {solve[1]:<5.2f}  "
              f"{order_s:>10.2f}  {kept:>7}  {built:>8.2f}")


def main() -> None:
    import sys

    if "--quick" in sys.argv:
        orderings()
        return
    world = ObjectWorld.generate(32, 2, 0)
    band_against_sparse()
    factorisations(world)
    logsumexp(world)
    print("\n== K^-1 and K^-3 from the Cholesky factor ==")
    rng = np.random.default_rng(3)
    for m in (290, 940):
        inverse_powers_at(m, rng)
    orderings()


if __name__ == "__main__":
    main()
