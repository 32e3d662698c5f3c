"""The low-level controller of the paper: a gravity-compensated PD torque law at the control rate.

    tau = clip(kp (q_target - q) - kd qdot + g(q) + c(q, qdot), -tau_max, tau_max)

where ``g + c`` are the simulated hand's gravity and Coriolis torques at its joints (MuJoCo's
``qfrc_bias``). The target is the command the loop sends (the exponentially filtered q_c). Because the
torque is proportional to how far the set point lies inside an object, the operator controls grasp force
by moving the set point into or out of the object, as on the real hand. The torque is held for the
physics steps of one control tick (a zero-order hold, as a 300 Hz motor driver does).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.sim.physics import SimParameters

__all__ = ["PDController"]


class PDController:
    """Joint torques [N m] from the target, the measured state and the bias torques."""

    def __init__(self, params: SimParameters, n_joints: int) -> None:
        self.kp = np.full(n_joints, params.kp_nm_per_rad)
        self.kd = np.full(n_joints, params.kd_nms_per_rad)
        self.limit = np.full(n_joints, params.torque_limit_nm)
        self.gravity_compensation = params.gravity_compensation

    def torque(
        self,
        q_target_rad: NDArray[np.float64],
        q_rad: NDArray[np.float64],
        qdot_rad_s: NDArray[np.float64],
        bias_nm: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        tau = self.kp * (q_target_rad - q_rad) - self.kd * qdot_rad_s
        if self.gravity_compensation:
            tau = tau + bias_nm
        return np.clip(tau, -self.limit, self.limit)
