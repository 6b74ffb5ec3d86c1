"""Central finite differences, the check every analytic gradient of the core is held to."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def central_gradient(
    value: Callable[[np.ndarray], float | np.ndarray],
    params: np.ndarray,
    step: float = 1e-6,
    coordinates: Sequence[int] | None = None,
) -> np.ndarray:
    """(value(x + h e_i) - value(x - h e_i)) / 2h for every coordinate i (or those given); an
    array-valued `value` gives its differences stacked on a last axis, as dK/dtheta is laid out."""
    params = np.asarray(params, dtype=np.float64)
    columns = []
    for i in range(len(params)) if coordinates is None else coordinates:
        offset = np.zeros_like(params)
        offset[i] = step
        plus, minus = np.asarray(value(params + offset)), np.asarray(value(params - offset))
        columns.append((plus - minus) / (2.0 * step))
    return np.stack(columns, axis=-1)


def assert_gradient(
    value: Callable[[np.ndarray], float | np.ndarray],
    gradient: np.ndarray,
    params: np.ndarray,
    *,
    step: float = 1e-6,
    rtol: float = 1e-5,
    atol: float = 1e-5,
    coordinates: Sequence[int] | None = None,
) -> None:
    """The analytic gradient at params (its last axis: the coordinates) equals the central
    differences of value, to rtol and atol (only the coordinates given, if any)."""
    analytic = np.asarray(gradient)
    if coordinates is not None:
        analytic = analytic[..., list(coordinates)]
    numeric = central_gradient(value, params, step, coordinates)
    np.testing.assert_allclose(analytic, numeric, rtol=rtol, atol=atol)
