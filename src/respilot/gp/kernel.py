"""The wrapped-angle kernel of paper eq. 2.

    k(x, x') = exp(-sum_i arccos(V(x_i) V(x'_i)^T)^2 / (2 l_i^2))

``arccos(cos x cos x' + sin x sin x')`` is the absolute wrapped difference |wrap(x - x')| in [0, pi];
it is computed as such (an atan2), which is exact and keeps the derivative finite where arccos's is not.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def wrapped_difference(x1: NDArray[np.float64], x2: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, d) and (m, d) angles -> (n, m, d) differences wrapped into (-pi, pi]."""
    difference = np.asarray(x1, dtype=np.float64)[:, None, :] - np.asarray(x2, dtype=np.float64)[None, :, :]
    return np.arctan2(np.sin(difference), np.cos(difference))


def angle_kernel(x1: NDArray[np.float64], x2: NDArray[np.float64], lengthscales: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n, m) kernel matrix between (n, d) and (m, d) angle sets with (d,) lengthscales [rad]."""
    scaled = wrapped_difference(x1, x2) / np.asarray(lengthscales, dtype=np.float64)
    return np.exp(-0.5 * np.einsum("nmd,nmd->nm", scaled, scaled))
