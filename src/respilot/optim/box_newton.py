"""Projected Newton with Levenberg-Marquardt damping for smooth objectives on a box.

The fast default solver of HKVM. Each iteration fixes the variables that sit on a bound with the
gradient pushing outward, takes a damped Newton step on the others with the exact Hessian, projects it
onto the box and accepts it when the actual decrease matches the quadratic model well enough (else it
raises the damping and retries). Warm-started at the previous frame's answer, it converges in two or
three iterations, quadratically, where SLSQP's quasi-Newton model needs ten or more.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dposv as _dposv

from respilot.optim.report import SolveReport, Status

ValueGradientHessian = Callable[[NDArray[np.float64]], tuple[float, NDArray[np.float64], NDArray[np.float64]]]


class BoxNewton:
    """Minimise f(x) subject to lower <= x <= upper.

    Args:
        lower, upper: (n,) bounds.
        decrease_tol: stop when the model predicts less decrease than this from the next step
            (the Newton decrement; the distance to the local optimum in objective units).
        gradient_tol: stop when the projected gradient's largest entry is below this.
        max_evals: evaluations of (f, g, H) allowed per solve.
    """

    def __init__(
        self,
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        *,
        decrease_tol: float = 1e-10,
        gradient_tol: float = 1e-9,
        max_evals: int = 30,
    ) -> None:
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.decrease_tol = decrease_tol
        self.gradient_tol = gradient_tol
        self.max_evals = max_evals
        self._eye = np.eye(self.lower.shape[0])

    def solve(self, fgh: ValueGradientHessian, x0: NDArray[np.float64], *, deadline_s: float | None = None) -> SolveReport:
        """Run from ``x0`` (clipped into the box); ``deadline_s`` is a ``time.perf_counter()`` instant."""
        lower, upper = self.lower, self.upper
        x = np.clip(x0, lower, upper)
        value, gradient, hessian = fgh(x)
        n_evals = 1
        damping = 0.0
        while True:
            if not (np.isfinite(value) and np.isfinite(gradient).all() and np.isfinite(hessian).all()):
                return SolveReport(x, value, Status.HELD, n_evals, "objective is not finite")
            blocked = ((x <= lower) & (gradient > 0.0)) | ((x >= upper) & (gradient < 0.0))
            free = ~blocked
            free_gradient = gradient[free]
            if free_gradient.size == 0 or np.max(np.abs(free_gradient)) <= self.gradient_tol:
                return SolveReport(x, value, Status.CONVERGED, n_evals)
            if n_evals >= self.max_evals:
                return SolveReport(x, value, Status.MAX_EVALS, n_evals, f"stopped after {n_evals} evaluations")
            if deadline_s is not None and time.perf_counter() >= deadline_s:
                return SolveReport(x, value, Status.TIMEOUT, n_evals, "time budget used up")
            free_hessian = hessian if not blocked.any() else hessian[np.ix_(free, free)]
            step_free = self._damped_step(free_hessian, free_gradient, damping)
            if step_free is None:
                damping = max(10.0 * damping, 1e-8 * (1.0 + np.abs(np.diag(free_hessian)).max()))
                continue
            trial = x + step_free if step_free.shape == x.shape else _scatter_add(x, free, step_free)
            np.clip(trial, lower, upper, out=trial)
            step = trial - x
            predicted = -(gradient @ step + 0.5 * step @ hessian @ step)
            if predicted <= self.decrease_tol:
                if predicted > 0.0 or not step.any():
                    return SolveReport(x, value, Status.CONVERGED, n_evals)
                # The projected step is no descent step (an indefinite model cut by the box): damp it.
                damping = max(10.0 * damping, 1e-6 * (1.0 + np.abs(np.diag(free_hessian)).max()))
                continue
            trial_value, trial_gradient, trial_hessian = fgh(trial)
            n_evals += 1
            ratio = (value - trial_value) / predicted if np.isfinite(trial_value) else -np.inf
            if ratio > 1e-4:
                x, value, gradient, hessian = trial, trial_value, trial_gradient, trial_hessian
                if ratio > 0.75:
                    damping = 0.0 if damping < 1e-6 else damping / 10.0
            else:
                damping = max(10.0 * damping, 1e-4 * (1.0 + np.abs(np.diag(free_hessian)).max()))

    def _damped_step(
        self, hessian: NDArray[np.float64], gradient: NDArray[np.float64], damping: float
    ) -> NDArray[np.float64] | None:
        """-(H + damping I)^-1 g, or None when that matrix is not positive definite."""
        matrix = hessian + damping * self._eye[: hessian.shape[0], : hessian.shape[0]] if damping else hessian
        # LAPACK's Cholesky solve in one call: info > 0 means "not positive definite".
        _, solution, info = _dposv(matrix, gradient, lower=0, overwrite_a=0, overwrite_b=0)
        if info != 0:
            return None
        return -solution


def _scatter_add(x: NDArray[np.float64], free: NDArray[np.bool_], step_free: NDArray[np.float64]) -> NDArray[np.float64]:
    out = x.copy()
    out[free] += step_free
    return out
