"""The IK baseline (paper Appendix B): each robot fingertip placed at the human's fingertip position.

    q_f* = argmin_{q_f}  ||p_tip_f(q) - h_tip_f||^2 + lambda ||q_f - q_f_ref||^2,  lower_f <= q_f <= upper_f

for every robot finger f that has a fingertip keypoint (Allegro: thumb, index, middle, ring). ``h_tip_f``
is the matching human fingertip (``RobotHand.human_keypoint``) in the canonical palm frame, placed in
the robot's palm frame as is: the human wrist (the canonical origin) at the palm frame's origin, no
scaling, orientation ignored, the palms aligned wrist to wrist: the human wrist sits at the robot
keypoint the hand description pairs with it (``human_origin_m`` overrides). With the human wrist at the
palm origin instead, the Allegro's fingertips (about 0.13 m from it) would reach the human's (about
0.18 m from the wrist when open) only when the hand is well flexed and the thumb almost never.

The regulariser ``lambda`` (default 1e-4 m^2/rad^2) pulls toward the previous output (``q_f_ref``,
``regularize_toward: previous``) or toward zero (``zero``). It makes every solve well posed: a finger has
four joints for a three-dimensional target, so without it the Hessian is singular along the finger's
self-motion, and an unreachable target has no unique closest configuration. Toward the previous output
it acts as a proximal term, with no bias at a held pose (repeated frames converge to the exact tip
position) and the smallest joint motion among equally good tips; 1e-4 m^2/rad^2 costs a 0.1 rad move
as much as a 1 mm tip error, a lag of about 1 % of a frame's motion in well-conditioned directions.
The price of the proximal form: along a finger's self-motion the output depends on the path taken,
not on the frame alone (``zero`` makes it a function of the frame, at a small constant tip bias).

The fingers' problems are independent (the cost is a sum over fingers, its Hessian block diagonal),
so they are solved together as one bound-constrained problem by :class:`respilot.optim.BoxNewton` with
the exact Hessian: one kinematics pass per evaluation for all fingers, and the minimiser of each
finger's problem is the same as a separate solve would give (``separate_solves: true`` runs them one
by one, as a reference). Warm start at the previous output (the zero configuration clipped into the
limits at the start). Joints of fingers without a fingertip keypoint keep their initial value.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from respilot.config.baselines import IKConfig, IKNewtonOptions
from respilot.config.load import validated
from respilot.errors import ConfigError
from respilot.frames import HandFrame, keypoint_index
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim import BoxNewton, SolveReport
from respilot.retarget.base import RetargetResult, Status, WarmStartedRetargeter

__all__ = ["IKConfig", "IKNewtonOptions", "IKObjective", "IKRetargeter"]

# Worst first: the status reported for a frame whose fingers were solved separately.
_SEVERITY = (Status.HELD, Status.TIMEOUT, Status.MAX_EVALS, Status.ROUNDOFF, Status.CONVERGED)


class IKObjective:
    """Summed squared fingertip error plus the regulariser, with exact gradient and Hessian.

        C(x) = sum_f ||p_tip_f(q) - t_f||^2 + lambda ||x - x_ref||^2

    over the variables ``x = q[variables]`` (the other joints fixed at ``base_q``). The Hessian's
    second-order part uses d2p/dq_j dq_l = a_j x dp/dq_l for j an ancestor of l or l itself.

    Args:
        hand: the robot hand.
        fingers: the fingers whose tips are matched (each with a fingertip keypoint).
        variables: (m,) joints solved for, declared order (default: the joints of ``fingers``).
        regularization: lambda [m^2/rad^2].
    """

    def __init__(
        self,
        hand: RobotHand,
        fingers: tuple[str, ...],
        *,
        variables: NDArray[np.intp] | None = None,
        regularization: float,
    ) -> None:
        self.hand = hand
        self.fingers = fingers
        self.tip_rows = np.array([hand.fingertips[f] for f in fingers], dtype=np.intp)
        if variables is None:
            variables = np.concatenate([np.arange(hand.fingers[f].start, hand.fingers[f].stop) for f in fingers])
        self.variables = np.asarray(variables, dtype=np.intp)
        self._all_joints = bool(np.array_equal(self.variables, np.arange(hand.n_joints)))
        self.regularization = float(regularization)
        n, k, m = hand.n_joints, len(hand.keypoint_names), len(self.variables)
        self._target = np.zeros((len(fingers), 3))
        self._reference = np.zeros(m)
        self._q = hand.clip(np.zeros(n))
        self._positions = np.zeros((k, 3))
        self._jacobians = np.zeros((k, 3, n))
        self._axes = np.zeros((k, 3, n))
        self._upper = hand.ancestor_mask[np.ix_(self.variables, self.variables)].astype(np.float64)
        self._diagonal = np.arange(m) * (m + 1)
        self._skew_map = np.zeros((3, 9))  # w @ map -> M with M @ v = v x w
        for row, col, axis, sign in ((0, 1, 2, 1), (0, 2, 1, -1), (1, 0, 2, -1), (1, 2, 0, 1), (2, 0, 1, 1), (2, 1, 0, -1)):
            self._skew_map[axis, 3 * row + col] = sign

    def set_problem(
        self, tips_m: NDArray[np.float64], reference_x: NDArray[np.float64], base_q: NDArray[np.float64] | None = None
    ) -> None:
        """Target tips (F, 3) [m] in palm frame, regulariser centre (m,), and the joints held fixed (n,)."""
        self._target[:] = tips_m
        self._reference[:] = reference_x
        if base_q is not None:
            self._q[:] = base_q

    def full_q(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The (n,) configuration with the variables set to ``x``."""
        if self._all_joints:
            return x
        q = self._q.copy()
        q[self.variables] = x
        return q

    def tip_error_sq(self, q: NDArray[np.float64]) -> float:
        """Summed squared tip error [m^2] of a full configuration."""
        self.hand.keypoint_positions_into(q, self._positions)
        residual = self._positions[self.tip_rows] - self._target
        return float(np.vdot(residual, residual))

    def value(self, x: NDArray[np.float64]) -> float:
        """C(x)."""
        difference = x - self._reference
        return self.tip_error_sq(self.full_q(x)) + self.regularization * float(difference @ difference)

    def value_gradient_hessian(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
        """C(x), its (m,) gradient and exact (m, m) Hessian."""
        positions, jacobians, axes = self._positions, self._jacobians, self._axes
        self.hand.keypoint_kinematics_into(self.full_q(x), positions, jacobians, axes)
        rows = self.tip_rows
        residual = positions[rows] - self._target  # (F, 3)
        tip_jacobians = jacobians[rows] if self._all_joints else jacobians[rows][:, :, self.variables]
        tip_axes = axes[rows] if self._all_joints else axes[rows][:, :, self.variables]
        m = x.shape[0]
        flat_j = tip_jacobians.reshape(-1, m)
        difference = x - self._reference
        lam = self.regularization
        gradient = 2.0 * (residual.reshape(-1) @ flat_j + lam * difference)
        hessian = flat_j.T @ flat_j
        # Second-order part: sum_f r_f . (a_j x J_l) = a_j . (J_l x r_f), for j ancestor-or-self of l.
        cross = np.matmul((residual @ self._skew_map).reshape(-1, 3, 3), tip_jacobians)  # J_l x r_f
        upper = (tip_axes.reshape(-1, m).T @ cross.reshape(-1, m)) * self._upper
        hessian += upper
        hessian += upper.T
        flat_h = hessian.reshape(-1)  # a view
        flat_h[self._diagonal] -= upper.reshape(-1)[self._diagonal] - lam  # diagonal counted twice above
        hessian *= 2.0
        value = float(np.vdot(residual, residual) + lam * (difference @ difference))
        return value, gradient, hessian


class IKRetargeter(WarmStartedRetargeter):
    """Fingertip IK with warm start: ``retarget()`` starts at (and regularises toward) the previous output."""

    name = "ik"
    config: IKConfig

    def __init__(self, hand: RobotHand, config: IKConfig | None = None) -> None:
        super().__init__(hand, validated(config if config is not None else IKConfig()))
        self.fingers: tuple[str, ...] = tuple(f for f in hand.fingers if f in hand.fingertips)
        if not self.fingers:
            raise ConfigError(f"hand {hand.name!r} has no finger with a fingertip keypoint; the IK baseline needs one")
        self.tip_keypoints: tuple[str, ...] = tuple(hand.keypoint_names[hand.fingertips[f]] for f in self.fingers)
        self.human_tip_keypoints: tuple[str, ...] = tuple(hand.human_keypoint(name) for name in self.tip_keypoints)
        self._human_rows = np.array([keypoint_index(name) for name in self.human_tip_keypoints], dtype=np.intp)
        self._origin = self._human_origin(hand)
        self.human_hand = HumanHand(self.config.human_hand.length_m, self.config.human_hand.breadth_m)
        lam = self.config.regularization
        self.objective = IKObjective(hand, self.fingers, regularization=lam)
        self._newton = self._solver(self.objective.variables)
        self._finger_objectives = [IKObjective(hand, (f,), regularization=lam) for f in self.fingers]
        self._finger_newtons = [self._solver(o.variables) for o in self._finger_objectives]
        self._initial_q = hand.clip(np.zeros(hand.n_joints))
        self._zero_x = np.zeros(len(self.objective.variables))
        self._q_previous = self._initial_q.copy()

    def _solver(self, variables: NDArray[np.intp]) -> BoxNewton:
        newton = self.config.newton
        return BoxNewton(
            self.hand.lower_rad[variables],
            self.hand.upper_rad[variables],
            decrease_tol=newton.decrease_tol,
            gradient_tol=newton.gradient_tol,
            max_evals=newton.max_evals,
        )

    def reset(self) -> None:
        self._q_previous = self._initial_q.copy()

    @property
    def previous_q(self) -> NDArray[np.float64]:
        """The warm start of the next frame (the last output)."""
        return self._q_previous.copy()

    def _human_origin(self, hand: RobotHand) -> NDArray[np.float64]:
        """The configured origin, or the robot keypoint paired with the human wrist (palms aligned)."""
        if self.config.human_origin_m is not None:
            return np.array(self.config.human_origin_m, dtype=np.float64)
        for k, spec in enumerate(hand.description.keypoints):
            if spec.human == "wrist":
                return hand.keypoint_positions(hand.clip(np.zeros(hand.n_joints)))[k].copy()
        return np.zeros(3)

    def human_tips(self, frame: HandFrame) -> NDArray[np.float64]:
        """(F, 3) target tip positions [m] in the robot palm frame, in :attr:`fingers` order."""
        keypoints = frame.keypoints_palm_m
        if keypoints is None:
            keypoints = self.human_hand.keypoints(frame.glove_angles_rad)
        return keypoints[self._human_rows] + self._origin

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        tips = self.human_tips(frame)
        q, status, cost, n_evals, message = self._solve_frame(tips, self._q_previous, start)
        self._q_previous = q
        elapsed_ms = (time.perf_counter() - start) * 1e3
        return RetargetResult(q.copy(), status, cost, n_evals, elapsed_ms, message)

    def solve_from(self, frame: HandFrame, q_init: NDArray[np.float64]) -> RetargetResult:
        """Solve ``frame`` from ``q_init`` (and, with ``regularize_toward: previous``, regularised toward it);
        the cost is the summed squared tip error, as :meth:`retarget`'s."""
        start = time.perf_counter()
        q, status, cost, n_evals, message = self._solve_frame(self.human_tips(frame), self.hand.clip(q_init), start)
        return RetargetResult(q, status, cost, n_evals, (time.perf_counter() - start) * 1e3, message)

    def restart_at(self, q: NDArray[np.float64]) -> None:
        self._q_previous = self.hand.clip(np.asarray(q, dtype=np.float64))

    def solve(
        self, human_tips_m: NDArray[np.float64], q_init: NDArray[np.float64], *, start_s: float | None = None
    ) -> SolveReport:
        """One stateless solve for (F, 3) target tips from ``q_init`` (the regulariser's centre when
        ``regularize_toward`` is ``previous``). The report's ``x`` is the full (n,) configuration (finite,
        within limits), its ``value`` the summed squared tip error [m^2]."""
        q, status, cost, n_evals, message = self._solve_frame(
            np.asarray(human_tips_m, dtype=np.float64), self.hand.clip(np.asarray(q_init, dtype=np.float64)), start_s
        )
        return SolveReport(q, cost, status, n_evals, message)

    def _solve_frame(
        self, tips: NDArray[np.float64], q_init: NDArray[np.float64], start_s: float | None
    ) -> tuple[NDArray[np.float64], Status, float, int, str]:
        budget = self.config.time_budget_ms
        deadline = None if budget is None else (start_s if start_s is not None else time.perf_counter()) + budget * 1e-3
        if not np.isfinite(tips).all():
            return q_init.copy(), Status.HELD, self.objective.tip_error_sq(q_init), 0, "target tips are not finite"
        if self.config.separate_solves:
            return self._solve_separately(tips, q_init, deadline)
        objective = self.objective
        x_init = q_init[objective.variables]
        reference = x_init if self.config.regularize_toward == "previous" else self._zero_x
        objective.set_problem(tips, reference, q_init)
        report = self._newton.solve(objective.value_gradient_hessian, x_init, deadline_s=deadline)
        status, message = report.status, report.message
        x = report.x
        if status is Status.HELD or not (np.isfinite(x).all() and np.isfinite(report.value)):
            q = q_init.copy()
            return q, Status.HELD, objective.tip_error_sq(q), report.n_evals, message or "solver returned a non-finite value"
        q = self.hand.clip(objective.full_q(x).copy())
        difference = x - reference
        cost = max(report.value - objective.regularization * float(difference @ difference), 0.0)
        return q, status, cost, report.n_evals, message

    def _solve_separately(
        self, tips: NDArray[np.float64], q_init: NDArray[np.float64], deadline: float | None
    ) -> tuple[NDArray[np.float64], Status, float, int, str]:
        q = q_init.copy()
        statuses, messages, n_evals, cost = [], [], 0, 0.0
        for f, (objective, newton) in enumerate(zip(self._finger_objectives, self._finger_newtons, strict=True)):
            x_init = q_init[objective.variables]
            reference = x_init if self.config.regularize_toward == "previous" else np.zeros_like(x_init)
            objective.set_problem(tips[f : f + 1], reference, q_init)
            report = newton.solve(objective.value_gradient_hessian, x_init, deadline_s=deadline)
            n_evals += report.n_evals
            status, x = report.status, report.x
            if status is Status.HELD or not (np.isfinite(x).all() and np.isfinite(report.value)):
                status, x = Status.HELD, x_init
                messages.append(f"{self.fingers[f]}: {report.message or 'solver returned a non-finite value'}")
                cost += objective.tip_error_sq(q_init)
            else:
                difference = x - reference
                cost += max(report.value - objective.regularization * float(difference @ difference), 0.0)
                if report.message:
                    messages.append(f"{self.fingers[f]}: {report.message}")
            statuses.append(status)
            q[objective.variables] = x
        status = min(statuses, key=lambda s: _SEVERITY.index(s) if s in _SEVERITY else 0)
        return self.hand.clip(q), status, cost, n_evals, "; ".join(messages)
