"""Central finite differences, the check every analytic gradient of the core is held to."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def central_gradient(
    value: Callable[[np.ndarray], float], params: np.ndarray, step: float = 1e-6
) -> np.ndarray:
    """(value(x + h e_i) - value(x - h e_i)) / 2h for every coordinate i."""
    numeric = np.zeros_like(params)
    for i in range(len(params)):
        offset = np.zeros_like(params)
        offset[i] = step
        numeric[i] = (value(params + offset) - value(params - offset)) / (2.0 * step)
    return numeric
