"""The fingertip constraint projection (paper eq. 5): project the desired configuration onto the pinch manifold.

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

Beyond the paper, each constrained finger may be held at its own distance (``project(..., distances_m=...)``): the
pinch intent ramps an engaging finger's distance from its current gap to d, and holds a finger that joins a pinch
at :attr:`ConstraintProjector.grasp_distances_m` (its fingertip sphere touching the thumb's).
"""

from __future__ import annotations

import time
from collections.abc import Collection, Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from respilot.constraints.problem import Kinematics, Problem
from respilot.constraints.separation import Separation
from respilot.constraints.settings import THUMB, ConstraintConfig, ConstraintResult
from respilot.errors import ConfigError, InvalidInputError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status

__all__ = ["ConstraintProjector"]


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
        self._kinematics = Kinematics(hand)
        self._q = self._kinematics.q  # the full configuration the problems evaluate (shared buffer)
        self._problems: dict[frozenset[str], Problem] = {}
        self._q_previous: NDArray[np.float64] | None = None
        self._infeasible_key: frozenset[str] | None = None
        self._held_above_m = self.config.held_distance_m - self.config.distance_m
        margin = self.config.self_collision_margin_m
        self.separation: Separation | None = (
            None
            if margin is None
            else Separation(hand, margin, tolerance_m=self.config.tolerance_m, max_evals=self.config.max_evals)
        )
        """The self-collision stage (None unless ``config.self_collision_margin_m`` is set)."""
        radii = {} if self.separation is None else self.separation.proxies.fingertip_radii_m
        self._grasp_m = MappingProxyType({f: radii[THUMB] + radii[f] for f in self.fingers if f in radii and THUMB in radii})

    @property
    def grasp_distances_m(self) -> Mapping[str, float]:
        """With the self-collision stage, per constrainable finger the distance [m] at which its fingertip sphere
        touches the thumb's (the two radii: 24 mm on the Allegro hand), the distance a finger that joins a pinch is
        held at (:meth:`respilot.pipeline.intent.PinchIntent.hold_distances_m`): two or three fingertips 1 cm from
        the thumb's have no room beside each other, touching it they do. Empty without the stage (the paper's
        projection holds every finger at d, fingertips overlapping as they may)."""
        return self._grasp_m

    def reset(self) -> None:
        """Forget the warm start (the next projection starts at its q_d)."""
        self._q_previous = None
        self._infeasible_key = None

    @property
    def previous_q(self) -> NDArray[np.float64] | None:
        """The warm start of the next projection (the last q_c), or None after reset."""
        return None if self._q_previous is None else self._q_previous.copy()

    # ------------------------------------------------------------------------------------ public
    def project(
        self, q_d: NDArray[np.float64], constrained: Collection[str], distances_m: Mapping[str, float] | None = None
    ) -> ConstraintResult:
        """q_c for the desired configuration ``q_d`` with the fingers ``constrained`` held at d from the thumb
        (``distances_m``: another distance [m] for some of them, e.g. :attr:`grasp_distances_m`).

        Warm-started at the previous q_c (q_d on the first call and after :meth:`reset`). While the
        same fingers stay infeasible frame after frame, the closest-feasible solve runs first (SLSQP
        only spends its evaluation limit on an unreachable distance).
        """
        start = time.perf_counter()
        key = frozenset(self._check_fingers(constrained))
        result = self._solve(q_d, constrained, self._q_previous, start, distances_m, closest_first=key == self._infeasible_key)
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
        distances_m: Mapping[str, float] | None = None,
    ) -> ConstraintResult:
        """One stateless projection from ``q_init`` (clipped; q_d when None); ``project`` without the state.

        Args:
            start_s: ``time.perf_counter()`` instant the time budget and ``time_ms`` count from
                (default: now).
            distances_m: per finger, a distance to hold other than d [m].
        """
        return self._solve(q_d, constrained, q_init, start_s if start_s is not None else time.perf_counter(), distances_m)

    def _solve(
        self,
        q_d: NDArray[np.float64],
        constrained: Collection[str],
        q_init: NDArray[np.float64] | None,
        start: float,
        distances_m: Mapping[str, float] | None = None,
        *,
        closest_first: bool = False,
    ) -> ConstraintResult:
        result = self._solve_tips(q_d, constrained, q_init, start, distances_m, closest_first=closest_first)
        if self.separation is None or result.status is Status.HELD:
            return result
        warm = self.hand.clip(q_init) if q_init is not None and np.isfinite(q_init).all() else None
        fingers = self._check_fingers(constrained)
        return self._separate(np.asarray(q_d, dtype=np.float64), result, fingers, start, warm, distances_m)

    def _separate(
        self,
        q_d: NDArray[np.float64],
        result: ConstraintResult,
        fingers: tuple[str, ...],
        start: float,
        warm: NDArray[np.float64] | None,
        distances_m: Mapping[str, float] | None = None,
    ) -> ConstraintResult:
        """The self-collision stage after the fingertip constraints: ``result`` as it is when every checked pair
        is clear; else the separated configuration (``infeasible`` when keeping the links apart broke a fingertip
        constraint the tip solve met), or ``result`` when the stage found no clear configuration either."""
        assert self.separation is not None
        budget = self.config.time_budget_ms
        deadline = None if budget is None else start + budget * 1e-3
        held_m = self._distances(fingers, distances_m) + self.config.feasible_m
        separated = self.separation.separate(q_d, result.q, fingers, held_m, deadline, warm)
        if separated is None:
            return result
        q, n_pairs = separated
        n_evals = result.n_evals + self.separation.last_evals
        kept, residual, off = "", 0.0, False
        if not np.isfinite(q).all():
            kept = "no finite configuration"
        else:
            residual = _worst(self.residuals(q, fingers, distances_m)) if fingers else 0.0
            off = residual > self.config.tolerance_m >= result.residual_m  # it broke a constraint the tip solve met
            if off and self.separation.any_close(q, fingers):  # neither clear nor on the constraints: the tips as asked
                kept = "no clear configuration keeps the fingertip constraints"
        if kept:
            message = result.message or f"self-collision stage: {kept}; tip solve kept"
            return result._replace(n_evals=n_evals, time_ms=_ms(start), message=message, separated_pairs=n_pairs)
        status, message = result.status, result.message
        if off:  # clear only off the constraints: the links kept apart win over the fingertip distance
            status = Status.INFEASIBLE
            message = f"self-collision stage: links kept apart, fingertip constraints off by up to {1e3 * residual:.1f} mm"
        return result._replace(
            q=q,
            status=status,
            cost=_squared(q - q_d),
            residual_m=residual,
            n_evals=n_evals,
            time_ms=_ms(start),
            message=message,
            separated_pairs=n_pairs,
        )

    def _solve_tips(
        self,
        q_d: NDArray[np.float64],
        constrained: Collection[str],
        q_init: NDArray[np.float64] | None,
        start: float,
        distances_m: Mapping[str, float] | None = None,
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
        problem = self._problem(fingers, distances_m)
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
                status, message = Status.TIMEOUT, f"time budget used up; {self._describe(problem, residuals)}"
            elif closest_status is Status.HELD:
                status, message = Status.HELD, "NLopt failed in the closest-feasible solve"
            elif _worst(residuals) > tolerance:
                status, message = Status.INFEASIBLE, f"closest feasible configuration: {self._describe(problem, residuals)}"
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
            message = f"time budget used up; {self._describe(problem, residuals)}"
        elif status is Status.MAX_EVALS and not message:
            message = f"stopped after {problem.n_evals} evaluations; {self._describe(problem, residuals)}"
        if status is None or status is Status.HELD or not (np.isfinite(q).all() and np.isfinite(residuals).all()):
            reason = message or "the solver produced a non-finite configuration"
            status, message, q = Status.HELD, f"{reason}; previous q_c held", safe
            residuals = self._residuals_at(problem, q)
        return ConstraintResult(q, status, _squared(q - q_d), _worst(residuals), problem.n_evals, _ms(start), message)

    def keep_clear(
        self, q: NDArray[np.float64], constrained: Collection[str], warm: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The self-collision stage alone on ``q`` (for a stage after the projection, e.g. a cross-fade of q_c):
        the closest configuration to ``q`` with every checked pair clear, the fingertips of ``constrained``
        exempt from the thumb's but without a distance to hold. ``q`` itself (clipped) when the stage is off
        or ``q`` is clear. ``warm``: where the solve starts (e.g. the previous command; default ``q``)."""
        q = self.hand.clip(self._check_q(q, "q"))
        if self.separation is None:
            return q
        start = None if warm is None else self.hand.clip(self._check_q(warm, "warm"))
        separated = self.separation.separate(q, q, self._check_fingers(constrained), None, None, start)
        return q if separated is None or not np.isfinite(separated[0]).all() else separated[0]

    def reachable_distances_m(self, *, samples: int = 4000, seed: int = 0) -> dict[str, tuple[float, float]]:
        """Per constrainable finger, the (smallest, largest) fingertip-to-thumb-tip distance [m] over ``samples``
        seeded configurations inside the limits: where a constraint's d can lie (sampling finds a slightly
        narrower range than the true one)."""
        rng = np.random.default_rng(seed)
        q = self.hand.lower_rad + rng.uniform(size=(samples, self.hand.n_joints)) * (self.hand.upper_rad - self.hand.lower_rad)
        thumb, out = self.hand.fingertips[THUMB], {}
        tips = np.stack([self.hand.keypoint_positions(qi) for qi in q])
        for finger in self.fingers:
            distance = np.linalg.norm(tips[:, self.hand.fingertips[finger]] - tips[:, thumb], axis=1)
            out[finger] = (float(distance.min()), float(distance.max()))
        return out

    def residuals(
        self, q: NDArray[np.float64], constrained: Collection[str], distances_m: Mapping[str, float] | None = None
    ) -> NDArray[np.float64]:
        """Signed ||tip_i - tip_thumb|| - d_i [m] for each finger of ``constrained`` (sorted as self.fingers);
        d_i is d unless ``distances_m`` gives the finger another."""
        q = self._check_q(q, "q")
        fingers = self._check_fingers(constrained)
        if not fingers:
            return np.zeros(0)
        return self._residuals_at(self._problem(fingers, distances_m), q)

    def constraint_jacobian(
        self, q: NDArray[np.float64], constrained: Collection[str], distances_m: Mapping[str, float] | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed residuals (m,) and their gradients (m, n) over all joints at ``q`` (zero off the chains)."""
        q = self._check_q(q, "q")
        fingers = self._check_fingers(constrained)
        gradient = np.zeros((len(fingers), self.hand.n_joints))
        if not fingers:
            return np.zeros(0), gradient
        problem = self._problem(fingers, distances_m)
        self._q[:] = q
        problem.evaluate(q[problem.index])
        gradient[:, problem.index] = problem.gradients
        return problem.values + self._held_above_m, gradient

    # ----------------------------------------------------------------------------------- helpers
    def _problem(self, fingers: tuple[str, ...], distances_m: Mapping[str, float] | None = None) -> Problem:
        """The problem of ``fingers``, holding each at its distance (d unless ``distances_m`` says otherwise)."""
        key = frozenset(fingers)
        problem = self._problems.get(key)
        if problem is None:
            problem = self._problems[key] = Problem(self._kinematics, self.config, fingers)
        problem.hold(self._distances(fingers, distances_m))
        return problem

    def _distances(self, fingers: tuple[str, ...], distances_m: Mapping[str, float] | None) -> NDArray[np.float64]:
        d = np.full(len(fingers), self.config.distance_m)
        for finger, value in (distances_m or {}).items():
            if finger not in fingers:
                continue
            if not (np.isfinite(value) and value > 0):
                raise InvalidInputError(f"the distance to hold {finger} at must be positive, got {value} m")
            d[fingers.index(finger)] = value
        return d

    def _finish(self, problem: Problem, q_pass: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The full configuration for the problem's best point (clipped), and its signed residuals."""
        q = q_pass.copy()
        x = problem.best_x
        clipped = np.clip(x, problem.lower, problem.upper)
        q[problem.index] = clipped
        if np.isnan(problem.best_values).any() or not np.array_equal(clipped, x):
            return q, self._residuals_at(problem, q)
        return q, problem.best_values + self._held_above_m

    def _residuals_at(self, problem: Problem, q: NDArray[np.float64]) -> NDArray[np.float64]:
        self._q[:] = q
        problem.evaluate(q[problem.index])
        return problem.values + self._held_above_m  # against d, not the distance the solvers aim at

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

    def _describe(self, problem: Problem, residuals: NDArray[np.float64]) -> str:
        parts = []
        for finger, residual, held in zip(problem.fingers, residuals, problem.distance, strict=True):
            d = round(float(held - self.config.feasible_m), 6)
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
