"""The NLopt problems of one set of constrained fingers: constraint values and gradients, SLSQP, closest feasible."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import nlopt
import numpy as np
from numpy.typing import NDArray

from respilot.constraints.settings import CLOSEST_WEIGHT, NLOPT_STATUS, THUMB, ConstraintConfig
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

__all__ = ["Kinematics", "Problem"]


@dataclass
class Kinematics:
    """The kinematics buffers the problems of one projector share: the full configuration (the joints
    that are not variables stay at the clipped q_d) and the keypoints' positions and Jacobians."""

    hand: RobotHand
    q: NDArray[np.float64] = field(init=False)
    positions: NDArray[np.float64] = field(init=False)
    jacobians: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        k, n = len(self.hand.keypoint_names), self.hand.n_joints
        self.q, self.positions, self.jacobians = np.zeros(n), np.zeros((k, 3)), np.zeros((k, 3, n))


class Problem:
    """The NLopt optimisers and buffers of one set of constrained fingers (built once, reused).

    Variables are the joints of the thumb and of the constrained fingers (``index``, declared order);
    the other joints of the kinematics buffer stay at the clipped q_d.
    """

    def __init__(self, kinematics: Kinematics, config: ConstraintConfig, fingers: tuple[str, ...]) -> None:
        hand = kinematics.hand
        self.kinematics = kinematics
        self.fingers = fingers
        every = np.arange(hand.n_joints)
        self.index = np.sort(np.concatenate([every[hand.fingers[f]] for f in (THUMB, *fingers)]))
        self.tips = np.array([hand.fingertips[f] for f in fingers], dtype=np.intp)
        self.thumb_tip = hand.fingertips[THUMB]
        n, m = self.index.size, len(fingers)
        self.lower = hand.lower_rad[self.index].copy()
        self.upper = hand.upper_rad[self.index].copy()
        self._band_m = config.feasible_m
        self.distance = np.full(m, config.held_distance_m)  # d from above: solved distances are never below d
        self.x_d = np.zeros(n)
        self.values = np.zeros(m)
        self.gradients = np.zeros((m, n))
        self._gradients_3d = self.gradients[:, None, :]
        rows = np.r_[self.thumb_tip, self.tips]
        self._position_gather = rows[:, None] * 3 + np.arange(3)
        self._jacobian_gather = (rows[:, None, None] * 3 + np.arange(3)[:, None]) * hand.n_joints + self.index
        self.n_evals = 0
        # Points within this of the constraints count as feasible when the best point is tracked.
        self.feasible_m = config.feasible_m
        self.best_x = np.zeros(n)
        self.best_values = np.full(m, np.nan)
        self.best_cost = np.inf
        self.best_violation = np.inf
        self.last_x = np.zeros(n)
        self.last_values = np.full(m, np.nan)
        self.last_cost = np.inf
        self.last_violation = np.inf

        self.slsqp = self._optimiser(config.max_evals)
        self.slsqp.set_min_objective(self._objective)
        self.slsqp.add_equality_mconstraint(self._constraints, np.full(m, self.feasible_m))
        self.slsqp.set_ftol_rel(config.ftol_rel)
        self.slsqp.set_xtol_rel(config.xtol_rel)

        self.closest = self._optimiser(max(config.max_evals, 200))
        self.closest.set_min_objective(self._closest_objective)
        self.closest.set_ftol_rel(1e-12)
        self.closest.set_ftol_abs(1e-24)
        self.closest.set_xtol_rel(1e-10)

    def hold(self, distances_m: NDArray[np.float64]) -> None:
        """Each constrained finger's fingertip-to-thumb-tip distance d_i [m] for the next solves (``fingers`` order),
        held from above like d."""
        self.distance[:] = distances_m + self._band_m

    def _optimiser(self, max_evals: int) -> nlopt.opt:
        opt = nlopt.opt(nlopt.LD_SLSQP, self.index.size)
        opt.set_exceptions_enabled(False)  # round-off and the like end the solve; the best point is kept
        opt.set_lower_bounds(self.lower)
        opt.set_upper_bounds(self.upper)
        opt.set_maxeval(max_evals)
        return opt

    # ----------------------------------------------------------------------------- evaluations
    def evaluate(self, x: NDArray[np.float64]) -> None:
        """Constraint values ||tip_i - tip_t|| - d_i and their gradients at x, into the buffers.

        d||p_i - p_t|| / dq = u^T (J_i - J_t) with u the unit vector from the thumb tip to tip i.
        """
        kinematics = self.kinematics
        q = kinematics.q
        q[self.index] = x
        positions, jacobians = kinematics.positions, kinematics.jacobians
        kinematics.hand.keypoint_kinematics_into(q, positions, jacobians)
        # One gather each for the thumb tip (row 0) and the constrained tips, on the variables' columns.
        tips = positions.take(self._position_gather)
        relative = jacobians.take(self._jacobian_gather)
        u = tips[1:] - tips[0]
        norms = np.sqrt((u * u).sum(axis=1))
        u /= np.maximum(norms, 1e-12)[:, None]
        relative[1:] -= relative[0]
        np.matmul(u[:, None, :], relative[1:], out=self._gradients_3d)
        np.subtract(norms, self.distance, out=self.values)

    def _objective(self, x: NDArray[np.float64], gradient: NDArray[np.float64]) -> float:
        # Half the cost: its Hessian is then the identity, SLSQP's initial quasi-Newton matrix (saves
        # about a quarter of the iterations compared with ||x - x_d||^2).
        diff = x - self.x_d
        if gradient.size:
            gradient[:] = diff
        return 0.5 * float(diff @ diff)

    def _constraints(self, result: NDArray[np.float64], x: NDArray[np.float64], gradient: NDArray[np.float64]) -> None:
        self.evaluate(x)
        self.n_evals += 1
        result[:] = self.values
        if gradient.size:
            gradient[:] = self.gradients
        violation = float(np.abs(self.values).max())
        diff = x - self.x_d
        cost = float(diff @ diff)
        if not (math.isfinite(violation) and math.isfinite(cost) and math.isfinite(float(self.gradients.sum()))):
            self.last_violation = math.inf
            return
        # The best point: the cheapest feasible one, or while none is feasible, the least infeasible.
        feasible, best_feasible = violation <= self.feasible_m, self.best_violation <= self.feasible_m
        if (feasible and (not best_feasible or cost < self.best_cost)) or (
            not feasible and not best_feasible and violation < self.best_violation
        ):
            self._keep(x, cost, violation)
        self.last_x[:] = x
        self.last_values[:] = self.values
        self.last_cost, self.last_violation = cost, violation

    def _closest_objective(self, x: NDArray[np.float64], gradient: NDArray[np.float64]) -> float:
        self.evaluate(x)
        self.n_evals += 1
        diff = x - self.x_d
        value = float(self.values @ self.values + CLOSEST_WEIGHT * (diff @ diff))
        if gradient.size:
            gradient[:] = 2.0 * (self.values @ self.gradients) + (2.0 * CLOSEST_WEIGHT) * diff
        if math.isfinite(value) and math.isfinite(float(self.gradients.sum())) and value < self.best_cost:
            self._keep(x, value, float(np.abs(self.values).max()))
        return value

    def _keep(self, x: NDArray[np.float64], cost: float, violation: float) -> None:
        self.best_x[:] = x
        self.best_values[:] = self.values
        self.best_cost, self.best_violation = cost, violation

    # ---------------------------------------------------------------------------------- solves
    def run_slsqp(self, x0: NDArray[np.float64], deadline_s: float | None) -> Status | None:
        """Eq. 5 by SLSQP from x0; the answer is left in best_x. None: the deadline had passed.

        The answer is the final iterate when SLSQP converged to a feasible point. Otherwise it is the
        best point evaluated: the cheapest one within ``feasible_m`` of the constraints, or the least
        infeasible one. (The final iterate is preferred because a point slightly infeasible on the
        side of q_d is a little cheaper than the converged one, but no answer.)
        """
        self.last_violation = np.inf
        status = self._run(self.slsqp, x0, deadline_s)
        if status is Status.CONVERGED and self.last_violation <= self.feasible_m:
            self.best_x[:] = self.last_x
            self.best_values[:] = self.last_values
            self.best_cost, self.best_violation = self.last_cost, self.last_violation
        return status

    def run_closest(self, x0: NDArray[np.float64], deadline_s: float | None) -> Status | None:
        """Minimise sum_i c_i^2 + w ||x - x_d||^2 on the box from x0; the best point is left in best_x."""
        return self._run(self.closest, x0, deadline_s)

    def _run(self, opt: nlopt.opt, x0: NDArray[np.float64], deadline_s: float | None) -> Status | None:
        x0 = np.clip(x0, self.lower, self.upper)
        self.best_x[:] = x0
        self.best_values[:] = np.nan
        self.best_cost, self.best_violation = np.inf, np.inf
        if deadline_s is not None:
            remaining = deadline_s - time.perf_counter()
            if remaining <= 0.0:
                return None
            opt.set_maxtime(remaining)
        else:
            opt.set_maxtime(0.0)
        try:
            opt.optimize(x0)
        except (RuntimeError, ValueError):
            return Status.HELD
        return NLOPT_STATUS.get(opt.last_optimize_result(), Status.HELD)
