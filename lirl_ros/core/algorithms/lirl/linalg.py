"""The GP's dense algebra: a Cholesky factor that survives rounding, K^-1 and K^-3 from it, and
how large a features x inducing array may be before the work goes in row blocks."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = [
    "DENSE_ENTRIES",
    "cholesky_inverse",
    "fits_dense",
    "inverse_powers",
    "robust_cholesky",
    "row_blocks",
    "symmetric",
]

#: Largest rows x inducing array formed at once (32 MiB of float64); larger inputs are taken
#: in row blocks (docs/lirl.md, 'Memory and the blocked objective'). Read at call time, so a
#: test may lower it.
DENSE_ENTRIES = 1 << 22
#: From this many inducing points on, inverse_powers forms K^-3 by trmm + syrk instead of two
#: matrix products (docs/lirl.md, 'GP algebra').
_TRIANGULAR_POWERS_FROM = 512


def fits_dense(rows: int, columns: int) -> bool:
    """Whether a rows x columns array is small enough to form whole."""
    return rows * columns <= DENSE_ENTRIES


def row_blocks(rows: int, columns: int) -> list[slice]:
    """Slices of `rows` rows, each block at most DENSE_ENTRIES entries of `columns` columns."""
    block = max(1, DENSE_ENTRIES // columns)
    return [slice(i, i + block) for i in range(0, rows, block)]


def robust_cholesky(matrix: np.ndarray, max_tries: int = 12) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor, adding jitter (1e-10 x mean diagonal, x10 per try) if needed."""
    scale = max(float(np.mean(np.diag(matrix))), 1e-300)
    for jitter in [0.0] + [1e-10 * scale * 10.0**i for i in range(max_tries)]:
        shifted = matrix + jitter * np.eye(len(matrix)) if jitter else matrix
        factor, info = sla.lapack.dpotrf(shifted, lower=1, clean=1)
        if info == 0:
            return factor, jitter
    raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")


def symmetric(half: np.ndarray, lower: bool) -> np.ndarray:
    """The full symmetric matrix from one triangle (the other is ignored)."""
    triangle = np.tril(half) if lower else np.triu(half)
    return triangle + (np.tril(triangle, -1) if lower else np.triu(triangle, 1)).T


def cholesky_inverse(chol: np.ndarray) -> np.ndarray:
    """K^-1 from K's lower Cholesky factor (LAPACK potri)."""
    inverse, info = sla.lapack.dpotri(chol, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"potri failed (info {info})")
    return symmetric(inverse, lower=True)


def inverse_powers(chol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K^-1 and K^-3 from K's lower Cholesky factor L (the GP term and the tr(K^-2) prior).

    Small m: K^-1 by LAPACK potri, K^-3 as two products. Large m: M = L^-1, K^-1 = M^T M, and
    K^-3 = B B^T with B = K^-1 M^T (a triangular product and a symmetric rank-m update).
    """
    if len(chol) < _TRIANGULAR_POWERS_FROM:
        inverse = cholesky_inverse(chol)
        return inverse, (inverse @ inverse) @ inverse
    factor_inverse, info = sla.lapack.dtrtri(chol, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"trtri failed (info {info})")
    inverse, info = sla.lapack.dlauum(factor_inverse, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"lauum failed (info {info})")
    inverse = symmetric(inverse, lower=True)
    half = sla.blas.dtrmm(1.0, factor_inverse, inverse, side=1, lower=1, trans_a=1)
    return inverse, symmetric(sla.blas.dsyrk(1.0, half), lower=False)
