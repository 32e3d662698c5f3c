"""The solvers of a keypoint-vector-matching objective and the choice between their answers.

Two solvers minimise the objective on the joint box: ``newton`` (projected Newton with the exact Hessian,
:class:`respilot.optim.BoxNewton`) and ``slsqp`` (the paper's NLopt LD_SLSQP). Both honour a per-frame
time budget counted from the frame's start. A cold start runs several (seed, solver) pairs and keeps
the lowest cost (:func:`better_of`).
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import VectorMatchingConfig
from respilot.errors import ConfigError
from respilot.hands.robot import RobotHand
from respilot.optim import BoxNewton, SlsqpSolver, SolveReport
from respilot.optim.report import Status

__all__ = ["VectorMatchingSolvers", "better_of", "cold_start_seeds"]


class _Objective(Protocol):
    def value_and_gradient(self, q: NDArray[np.float64], gradient_out: NDArray[np.float64]) -> float: ...

    def value_gradient_hessian(self, q: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]: ...


class VectorMatchingSolvers:
    """Both solvers of one method, built once from its settings and reused every frame."""

    def __init__(self, hand: RobotHand, config: VectorMatchingConfig) -> None:
        newton, slsqp = config.newton, config.slsqp
        self.newton = BoxNewton(
            hand.lower_rad,
            hand.upper_rad,
            decrease_tol=newton.decrease_tol,
            gradient_tol=newton.gradient_tol,
            max_evals=newton.max_evals,
        )
        self.slsqp = SlsqpSolver(
            hand.lower_rad, hand.upper_rad, ftol_rel=slsqp.ftol_rel, xtol_rel=slsqp.xtol_rel, max_evals=slsqp.max_evals
        )
        self.solver = config.solver
        self.time_budget_ms = config.time_budget_ms

    def deadline(self, start_s: float | None) -> float | None:
        """The ``time.perf_counter()`` instant the frame's budget ends (None: no budget)."""
        if self.time_budget_ms is None:
            return None
        return (start_s if start_s is not None else time.perf_counter()) + self.time_budget_ms * 1e-3

    def solve(
        self,
        objective: _Objective,
        q_init: NDArray[np.float64],
        *,
        solver: str | None = None,
        deadline_s: float | None = None,
        slsqp: SlsqpSolver | None = None,
    ) -> SolveReport:
        """Minimise ``objective`` (already set to this frame's targets) from ``q_init``.

        Args:
            solver: ``newton`` or ``slsqp`` (default: the configured one).
            deadline_s: stop by this ``time.perf_counter()`` instant (None: no limit).
            slsqp: an SLSQP solver with other tolerances (a tight reference).
        """
        kind = solver or self.solver
        if slsqp is not None or kind == "slsqp":
            return (slsqp or self.slsqp).solve(objective.value_and_gradient, q_init, deadline_s=deadline_s)
        if kind != "newton":
            raise ConfigError(f"the vector-matching solver must be 'newton' or 'slsqp', got {kind!r}")
        return self.newton.solve(objective.value_gradient_hessian, q_init, deadline_s=deadline_s)


def better_of(first: SolveReport, second: SolveReport) -> SolveReport:
    """The lower-cost of two solves of one frame (a held or non-finite one never wins over one that is
    not), counting both solves' evaluations."""

    def usable(report: SolveReport) -> bool:
        return report.status is not Status.HELD and bool(np.isfinite(report.value))

    best = second if usable(second) and (not usable(first) or second.value < first.value) else first
    return best._replace(n_evals=first.n_evals + second.n_evals)


def cold_start_seeds(hand: RobotHand, names: tuple[str, ...]) -> tuple[NDArray[np.float64], ...]:
    """The named cold-start configurations: ``rest`` (zero, clipped into the limits), ``mid`` (mid-range)."""
    table = {"rest": hand.clip(np.zeros(hand.n_joints)), "mid": 0.5 * (hand.lower_rad + hand.upper_rad)}
    return tuple(table[name].copy() for name in names)
