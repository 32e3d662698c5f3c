"""NLopt's SLSQP on a box: the paper's solver and respilot's reference mode.

One NLopt optimiser is built per problem size and bounds and reused for every frame (building one
costs more than a warm-started solve). The best point evaluated is tracked, so an NLopt
round-off exception still yields an answer.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import nlopt
import numpy as np
from numpy.typing import NDArray

from respilot.optim.report import SolveReport, Status

ValueAndGradient = Callable[[NDArray[np.float64], NDArray[np.float64]], float]

_STATUS = {
    nlopt.SUCCESS: Status.CONVERGED,
    nlopt.STOPVAL_REACHED: Status.CONVERGED,
    nlopt.FTOL_REACHED: Status.CONVERGED,
    nlopt.XTOL_REACHED: Status.CONVERGED,
    nlopt.MAXEVAL_REACHED: Status.MAX_EVALS,
    nlopt.MAXTIME_REACHED: Status.TIMEOUT,
}


class SlsqpSolver:
    """Minimise f(x) on lower <= x <= upper with NLopt ``LD_SLSQP``.

    Args:
        ftol_rel, xtol_rel: NLopt's relative stopping tolerances on f and x.
        max_evals: objective evaluations per solve (0 = unlimited).
    """

    def __init__(
        self,
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        *,
        ftol_rel: float = 1e-6,
        xtol_rel: float = 0.0,
        max_evals: int = 200,
    ) -> None:
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self._opt = nlopt.opt(nlopt.LD_SLSQP, self.lower.shape[0])
        self._opt.set_lower_bounds(self.lower)
        self._opt.set_upper_bounds(self.upper)
        self._opt.set_ftol_rel(ftol_rel)
        self._opt.set_xtol_rel(xtol_rel)
        self._opt.set_maxeval(max_evals)

    def solve(self, fg: ValueAndGradient, x0: NDArray[np.float64], *, deadline_s: float | None = None) -> SolveReport:
        """Run from ``x0`` (clipped into the box); ``deadline_s`` is a ``time.perf_counter()`` instant."""
        best_x = np.clip(x0, self.lower, self.upper)
        best = _Best(np.inf, best_x.copy(), 0)

        def objective(x: NDArray[np.float64], gradient: NDArray[np.float64]) -> float:
            value = fg(x, gradient if gradient.size else np.empty_like(x))
            best.n_evals += 1
            if value < best.value:
                best.value = value
                best.x[:] = x
            return value

        self._opt.set_min_objective(objective)
        if deadline_s is not None:
            remaining = deadline_s - time.perf_counter()
            if remaining <= 0.0:
                value = fg(best_x, np.empty_like(best_x))
                return SolveReport(best_x, value, Status.TIMEOUT, 1, "time budget used up before the solve")
            self._opt.set_maxtime(remaining)
        else:
            self._opt.set_maxtime(0.0)
        try:
            self._opt.optimize(best_x)
            status = _STATUS.get(self._opt.last_optimize_result(), Status.CONVERGED)
            message = ""
        except nlopt.RoundoffLimited:
            status, message = Status.ROUNDOFF, "NLopt: roundoff limited"
        except (RuntimeError, ValueError) as error:
            status, message = Status.HELD, f"NLopt failed: {error}"
        if not np.isfinite(best.value):
            status, message = Status.HELD, message or "no finite objective value was seen"
        return SolveReport(best.x, float(best.value), status, best.n_evals, message)


@dataclass
class _Best:
    """The best point seen during one solve."""

    value: float
    x: NDArray[np.float64]
    n_evals: int
