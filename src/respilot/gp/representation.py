"""The paper's angle representation: V(q) rows [cos q_i, sin q_i] and its inverse a() (per-row atan2).

Learning in this representation avoids the wrap-around discontinuity of raw angles; a() of any
non-zero row is an angle in (-pi, pi].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def rows_from_angles(angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """V(q): (..., m) angles -> (..., m, 2) rows [cos, sin]."""
    angles = np.asarray(angles_rad, dtype=np.float64)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def angles_from_rows(rows: NDArray[np.float64]) -> NDArray[np.float64]:
    """a(V): (..., m, 2) rows -> (..., m) angles [rad], the angle each row makes with the x axis."""
    rows = np.asarray(rows, dtype=np.float64)
    return np.arctan2(rows[..., 1], rows[..., 0])
