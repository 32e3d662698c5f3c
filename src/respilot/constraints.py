"""Fingertip constraints (paper eq. 5): project the desired configuration onto the pinch manifold.

    q_c = argmin_q ||q - q_d||^2  s.t.  ||tip_i(q) - tip_thumb(q)|| = d  for i in R_c,  lower <= q <= upper

with d = 0.01 m (the paper's value) and R_c a set of non-thumb fingers, toggled by the operator (foot
pedals). A stage of the real-time pipeline: q_d from the residual GP in, q_c out (then the filter).

Only the joints of the thumb and of the constrained fingers enter a constraint, so the other joints
stay at q_d exactly (clipped) and the solve has 8 or 12 variables, not 16. Solved with NLopt LD_SLSQP
(the paper's solver) with analytic gradients from the keypoint Jacobians, warm-started at the previous
q_c; one optimiser is built per set of constrained fingers and reused. When the distance cannot be
reached (joint limits, a d longer than the fingers), the closest feasible configuration is returned
with status INFEASIBLE. Tip keypoints are the fingertip sphere centres (radius 12 mm on the Allegro),
so d = 1 cm squeezes the two fingertips into each other, as the paper does to keep a firm pinch.
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection
from dataclasses import dataclass
from typing import NamedTuple

import nlopt
import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError, InvalidInputError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

__all__ = ["THUMB", "ConstraintConfig", "ConstraintProjector", "ConstraintResult"]

THUMB = "thumb"
"""The finger the others are constrained to (the finger of that name in the hand description)."""

_CLOSEST_WEIGHT = 1e-8
"""Weight [m^2/rad^2] of ||q - q_d||^2 in the closest-feasible objective: picks one configuration among
the equally close ones and moves the distance by about 1e-8 m/rad of joint travel, nothing measurable."""

_NLOPT_STATUS = {
    nlopt.SUCCESS: Status.CONVERGED,
    nlopt.STOPVAL_REACHED: Status.CONVERGED,
    nlopt.FTOL_REACHED: Status.CONVERGED,
    nlopt.XTOL_REACHED: Status.CONVERGED,
    nlopt.ROUNDOFF_LIMITED: Status.CONVERGED,  # as good as converged; feasibility is checked separately
    nlopt.MAXEVAL_REACHED: Status.MAX_EVALS,
    nlopt.MAXTIME_REACHED: Status.TIMEOUT,
}


@dataclass(frozen=True)
class ConstraintConfig:
    """Settings of the constraint projection.

    Attributes:
        distance_m: d, the fingertip-to-thumb-tip keypoint distance to hold [m] (the paper: 0.01).
        ftol_rel, xtol_rel: NLopt's relative stopping tolerances on the cost and on q.
        max_evals: SLSQP evaluations per solve (the closest-feasible solve, run when SLSQP ends off
            the constraints, gets max(max_evals, 200) more).
        tolerance_m: a constraint counts as satisfied when the distance is within this of d [m].
        time_budget_ms: per-projection time cap [ms] or None.
    """

    distance_m: float = 0.01
    ftol_rel: float = 1e-8
    xtol_rel: float = 1e-8
    max_evals: int = 100
    tolerance_m: float = 1e-5
    time_budget_ms: float | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.distance_m) and self.distance_m > 0):
            raise ConfigError(f"constraint distance_m must be positive, got {self.distance_m}")
        for name in ("ftol_rel", "xtol_rel"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"constraint {name} must be >= 0, got {value}")
        if self.max_evals < 1:
            raise ConfigError(f"constraint max_evals must be >= 1, got {self.max_evals}")
        if not (np.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise ConfigError(f"constraint tolerance_m must be positive, got {self.tolerance_m}")
        if self.time_budget_ms is not None and not self.time_budget_ms > 0:
            raise ConfigError(f"constraint time_budget_ms must be positive or None, got {self.time_budget_ms}")


class ConstraintResult(NamedTuple):
    """One projection.

    Attributes:
        q: (n,) constrained configuration q_c [rad], declared joint order; finite, within limits.
        status: CONVERGED, INFEASIBLE (closest feasible returned), TIMEOUT, MAX_EVALS or HELD.
        cost: ||q - q_d||^2 [rad^2].
        residual_m: max over R_c of | ||tip_i - tip_thumb|| - d | at ``q`` [m] (0.0 for an empty R_c).
        n_evals: constraint (kinematics) evaluations used.
        time_ms: wall time of the call [ms].
        message: detail for a status other than CONVERGED ("" otherwise).
    """

    q: NDArray[np.float64]
    status: Status
    cost: float
    residual_m: float
    n_evals: int
    time_ms: float
    message: str = ""


class _Problem:
    """The NLopt optimisers and buffers of one set of constrained fingers (built once, reused).

    Variables are the joints of the thumb and of the constrained fingers (``index``, declared order);
    the other joints of the kinematics buffer stay at the clipped q_d.
    """

    def __init__(self, projector: ConstraintProjector, fingers: tuple[str, ...]) -> None:
        hand, config = projector.hand, projector.config
        self.projector = projector
        self.fingers = fingers
        every = np.arange(hand.n_joints)
        self.index = np.sort(np.concatenate([every[hand.fingers[f]] for f in (THUMB, *fingers)]))
        self.tips = np.array([hand.fingertips[f] for f in fingers], dtype=np.intp)
        self.thumb_tip = hand.fingertips[THUMB]
        n, m = self.index.size, len(fingers)
        self.lower = hand.lower_rad[self.index].copy()
        self.upper = hand.upper_rad[self.index].copy()
        self.distance = config.distance_m
        self.x_d = np.zeros(n)
        self.values = np.zeros(m)
        self.gradients = np.zeros((m, n))
        self._gradients_3d = self.gradients[:, None, :]
        rows = np.r_[self.thumb_tip, self.tips]
        self._position_gather = rows[:, None] * 3 + np.arange(3)
        self._jacobian_gather = (rows[:, None, None] * 3 + np.arange(3)[:, None]) * hand.n_joints + self.index
        self.n_evals = 0
        # Points within this of the constraints count as feasible when the best point is tracked.
        self.feasible_m = 1e-3 * config.tolerance_m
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

    def _optimiser(self, max_evals: int) -> nlopt.opt:
        opt = nlopt.opt(nlopt.LD_SLSQP, self.index.size)
        opt.set_exceptions_enabled(False)  # round-off and the like end the solve; the best point is kept
        opt.set_lower_bounds(self.lower)
        opt.set_upper_bounds(self.upper)
        opt.set_maxeval(max_evals)
        return opt

    # ----------------------------------------------------------------------------- evaluations
    def evaluate(self, x: NDArray[np.float64]) -> None:
        """Constraint values ||tip_i - tip_t|| - d and their gradients at x, into the buffers.

        d||p_i - p_t|| / dq = u^T (J_i - J_t) with u the unit vector from the thumb tip to tip i.
        """
        projector = self.projector
        q = projector._q
        q[self.index] = x
        positions, jacobians = projector._positions, projector._jacobians
        projector.hand.keypoint_kinematics_into(q, positions, jacobians)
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
        value = float(self.values @ self.values + _CLOSEST_WEIGHT * (diff @ diff))
        if gradient.size:
            gradient[:] = 2.0 * (self.values @ self.gradients) + (2.0 * _CLOSEST_WEIGHT) * diff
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
        return _NLOPT_STATUS.get(opt.last_optimize_result(), Status.HELD)


class ConstraintProjector:
    """Paper eq. 5 with warm start: ``project()`` starts from the previous q_c (q_d on the first call).

    Args:
        hand: the robot hand; it needs a finger named ``"thumb"`` with a fingertip keypoint, and the
            constrainable fingers are its other fingers with fingertip keypoints (``hand.fingertips``).
        config: settings (default: :class:`ConstraintConfig()`, the paper's d = 1 cm).
    """

    def __init__(self, hand: RobotHand, config: ConstraintConfig | None = None) -> None:
        self.hand = hand
        self.config = config if config is not None else ConstraintConfig()
        if THUMB not in hand.fingertips or THUMB not in hand.fingers:
            raise ConfigError(
                f"hand {hand.name!r} has no finger {THUMB!r} with a fingertip keypoint to constrain the others to; "
                f"fingers with tips: {', '.join(hand.fingertips) or '(none)'}"
            )
        self.fingers: tuple[str, ...] = tuple(f for f in hand.fingertips if f != THUMB and f in hand.fingers)
        """The constrainable fingers, in the hand's keypoint order."""
        self._q = np.zeros(hand.n_joints)
        self._positions = np.zeros((len(hand.keypoint_names), 3))
        self._jacobians = np.zeros((len(hand.keypoint_names), 3, hand.n_joints))
        self._problems: dict[frozenset[str], _Problem] = {}
        self._q_previous: NDArray[np.float64] | None = None
        self._infeasible_key: frozenset[str] | None = None

    def reset(self) -> None:
        """Forget the warm start (the next projection starts at its q_d)."""
        self._q_previous = None
        self._infeasible_key = None

    @property
    def previous_q(self) -> NDArray[np.float64] | None:
        """The warm start of the next projection (the last q_c), or None after reset."""
        return None if self._q_previous is None else self._q_previous.copy()

    # ------------------------------------------------------------------------------------ public
    def project(self, q_d: NDArray[np.float64], constrained: Collection[str]) -> ConstraintResult:
        """q_c for the desired configuration ``q_d`` with the fingers ``constrained`` held at d from the thumb.

        Warm-started at the previous q_c (q_d on the first call and after :meth:`reset`). While the
        same fingers stay infeasible frame after frame, the closest-feasible solve runs first (SLSQP
        only spends its evaluation limit on an unreachable distance).
        """
        start = time.perf_counter()
        key = frozenset(self._check_fingers(constrained))
        result = self._solve(q_d, constrained, self._q_previous, start, closest_first=key == self._infeasible_key)
        if result.status is not Status.HELD:
            self._q_previous = result.q.copy()
        self._infeasible_key = key if result.status is Status.INFEASIBLE else None
        return result

    def solve(
        self,
        q_d: NDArray[np.float64],
        constrained: Collection[str],
        q_init: NDArray[np.float64] | None = None,
        *,
        start_s: float | None = None,
    ) -> ConstraintResult:
        """One stateless projection from ``q_init`` (clipped; q_d when None); ``project`` without the state.

        Args:
            start_s: ``time.perf_counter()`` instant the time budget and ``time_ms`` count from
                (default: now).
        """
        return self._solve(q_d, constrained, q_init, start_s if start_s is not None else time.perf_counter())

    def _solve(
        self,
        q_d: NDArray[np.float64],
        constrained: Collection[str],
        q_init: NDArray[np.float64] | None,
        start: float,
        *,
        closest_first: bool = False,
    ) -> ConstraintResult:
        q_d = self._check_q(q_d, "q_d")
        fingers = self._check_fingers(constrained)
        q_pass = self.hand.clip(q_d)
        if not fingers:
            return ConstraintResult(q_pass, Status.CONVERGED, _squared(q_pass - q_d), 0.0, 0, _ms(start))
        # The safe fallback (HELD) is the warm start: the previous q_c, or q_d on a cold start.
        safe = self.hand.clip(q_init) if q_init is not None and np.isfinite(q_init).all() else q_pass
        problem = self._problem(fingers)
        self._q[:] = q_pass
        problem.x_d[:] = q_d[problem.index]
        problem.n_evals = 0
        budget = self.config.time_budget_ms
        deadline = None if budget is None else start + budget * 1e-3
        tolerance = self.config.tolerance_m

        status: Status | None = None
        message = ""
        q, residuals = safe, np.full(len(fingers), np.inf)
        if not closest_first:
            status = problem.run_slsqp(safe[problem.index], deadline)
            q, residuals = self._finish(problem, q_pass)
            if status is None:
                status, message = Status.TIMEOUT, "time budget used up before the solve"
            elif status is Status.HELD:
                message = "NLopt failed"
        if closest_first or (status in (Status.CONVERGED, Status.MAX_EVALS) and _worst(residuals) > tolerance):
            # Infeasible, or SLSQP lost its way: find the closest configuration the hand can reach.
            closest_status = problem.run_closest(q[problem.index], deadline)
            q_closest, residuals_closest = self._finish(problem, q_pass)
            if _worst(residuals_closest) < _worst(residuals):
                q, residuals = q_closest, residuals_closest
            if closest_status is None or closest_status is Status.TIMEOUT:
                status, message = Status.TIMEOUT, f"time budget used up; {self._describe(fingers, residuals)}"
            elif closest_status is Status.HELD:
                status, message = Status.HELD, "NLopt failed in the closest-feasible solve"
            elif _worst(residuals) > tolerance:
                status, message = Status.INFEASIBLE, f"closest feasible configuration: {self._describe(fingers, residuals)}"
            else:
                # Reachable after all: minimise the cost, now from a feasible start.
                status = problem.run_slsqp(q[problem.index], deadline) or Status.TIMEOUT
                q_again, residuals_again = self._finish(problem, q_pass)
                if status is not Status.HELD and _worst(residuals_again) <= tolerance:
                    q, residuals = q_again, residuals_again
                else:
                    status = Status.MAX_EVALS
                    message = "the constraints are met, but SLSQP could not minimise the cost from there"
        if status is Status.TIMEOUT and not message:
            message = f"time budget used up; {self._describe(fingers, residuals)}"
        elif status is Status.MAX_EVALS and not message:
            message = f"stopped after {problem.n_evals} evaluations; {self._describe(fingers, residuals)}"
        if status is None or status is Status.HELD or not (np.isfinite(q).all() and np.isfinite(residuals).all()):
            reason = message or "the solver produced a non-finite configuration"
            status, message, q = Status.HELD, f"{reason}; previous q_c held", safe
            residuals = self._residuals_at(problem, q)
        return ConstraintResult(q, status, _squared(q - q_d), _worst(residuals), problem.n_evals, _ms(start), message)

    def residuals(self, q: NDArray[np.float64], constrained: Collection[str]) -> NDArray[np.float64]:
        """Signed ||tip_i - tip_thumb|| - d [m] for each finger of ``constrained`` (sorted as self.fingers)."""
        q = self._check_q(q, "q")
        fingers = self._check_fingers(constrained)
        if not fingers:
            return np.zeros(0)
        return self._residuals_at(self._problem(fingers), q)

    def constraint_jacobian(
        self, q: NDArray[np.float64], constrained: Collection[str]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed residuals (m,) and their gradients (m, n) over all joints at ``q`` (zero off the chains)."""
        q = self._check_q(q, "q")
        fingers = self._check_fingers(constrained)
        gradient = np.zeros((len(fingers), self.hand.n_joints))
        if not fingers:
            return np.zeros(0), gradient
        problem = self._problem(fingers)
        self._q[:] = q
        problem.evaluate(q[problem.index])
        gradient[:, problem.index] = problem.gradients
        return problem.values.copy(), gradient

    # ----------------------------------------------------------------------------------- helpers
    def _problem(self, fingers: tuple[str, ...]) -> _Problem:
        key = frozenset(fingers)
        problem = self._problems.get(key)
        if problem is None:
            problem = self._problems[key] = _Problem(self, fingers)
        return problem

    def _finish(self, problem: _Problem, q_pass: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The full configuration for the problem's best point (clipped), and its signed residuals."""
        q = q_pass.copy()
        x = problem.best_x
        clipped = np.clip(x, problem.lower, problem.upper)
        q[problem.index] = clipped
        if np.isnan(problem.best_values).any() or not np.array_equal(clipped, x):
            return q, self._residuals_at(problem, q)
        return q, problem.best_values.copy()

    def _residuals_at(self, problem: _Problem, q: NDArray[np.float64]) -> NDArray[np.float64]:
        self._q[:] = q
        problem.evaluate(q[problem.index])
        return problem.values.copy()

    def _check_q(self, q: object, what: str) -> NDArray[np.float64]:
        array = np.asarray(q, dtype=np.float64)
        if array.shape != (self.hand.n_joints,):
            raise InvalidInputError(f"{what} must have shape ({self.hand.n_joints},), got {array.shape}")
        bad = np.flatnonzero(~np.isfinite(array))
        if bad.size:
            raise InvalidInputError(f"{what}: {self.hand.joint_names[bad[0]]} = {array[bad[0]]} is not finite")
        return array

    def _check_fingers(self, constrained: Collection[str]) -> tuple[str, ...]:
        if isinstance(constrained, str):
            raise ConfigError(f"constrained fingers must be a collection of names, got the string {constrained!r}")
        names = set()
        for name in constrained:
            if name == THUMB:
                raise ConfigError(
                    f"the {THUMB} cannot be constrained to itself; constrainable fingers: {', '.join(self.fingers)}"
                )
            if name not in self.fingers:
                raise UnknownNameError("constrained finger", name, self.fingers)
            names.add(name)
        return tuple(f for f in self.fingers if f in names)

    def _describe(self, fingers: tuple[str, ...], residuals: NDArray[np.float64]) -> str:
        d = self.config.distance_m
        parts = []
        for finger, residual in zip(fingers, residuals, strict=True):
            if abs(residual) > self.config.tolerance_m:
                side = "beyond" if residual > 0 else "short of"
                parts.append(f"{finger} tip {d + residual:.4f} m from the {THUMB} tip, {abs(residual):.4f} m {side} d = {d} m")
        return "; ".join(parts) or f"the constraints are met (within {self.config.tolerance_m} m)"


def _worst(residuals: NDArray[np.float64]) -> float:
    """max_i |residual_i| (inf when one is not finite, 0.0 for none)."""
    if residuals.size == 0:
        return 0.0
    worst = float(np.abs(residuals).max())
    return worst if np.isfinite(worst) else float("inf")


def _squared(v: NDArray[np.float64]) -> float:
    return float(v @ v)


def _ms(start: float) -> float:
    return (time.perf_counter() - start) * 1e3
