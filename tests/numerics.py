"""Numerical helpers shared by the tests of the vector-matching methods."""

from __future__ import annotations

import numpy as np

from respilot.retarget.vector_matching import WeightedVectorObjective


def finite_differences(objective: WeightedVectorObjective, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference gradient (from values) and Hessian (from analytic gradients) at ``q``."""
    n = q.shape[0]
    numeric_g, numeric_h = np.zeros(n), np.zeros((n, n))
    for j in range(n):
        step = np.zeros(n)
        step[j] = 1e-6
        numeric_g[j] = (objective.value(q + step) - objective.value(q - step)) / 2e-6
        plus, minus = np.zeros(n), np.zeros(n)
        objective.value_and_gradient(q + step, plus)
        objective.value_and_gradient(q - step, minus)
        numeric_h[:, j] = (plus - minus) / 2e-6
    return numeric_g, numeric_h
