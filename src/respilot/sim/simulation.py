"""One simulated hand (and its scene) stepped at the control rate under the PD torque controller.

:class:`HandSimulation` owns the compiled MuJoCo model and its state. :meth:`HandSimulation.step` takes
one command (joint targets in the hand's declared order, mapped to MuJoCo by joint name, never by
position), computes the PD torques once, and runs the physics steps of one control tick. After each
tick it checks that the physics is sound: a non-finite state or a contact penetration deeper than
:data:`MAX_PENETRATION_M` raises :class:`~respilot.errors.SimulationError` naming the time and what
went wrong, so a run stops instead of recording nonsense.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import SimulationError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.sim import require_mujoco
from respilot.sim.control import PDController
from respilot.sim.hand_model import MOTOR_PREFIX, compile_spec, keypoint_site
from respilot.sim.physics import SimParameters

__all__ = ["MAX_PENETRATION_M", "BodyPose", "HandSimulation"]

MAX_PENETRATION_M = 0.01
"""Contact penetration beyond which the physics is declared unstable [m] (soft contacts sink < 2 mm here)."""


class BodyPose(NamedTuple):
    """A free body's pose in the world: position [m] and orientation quaternion (w, x, y, z)."""

    position_m: NDArray[np.float64]
    quaternion_wxyz: NDArray[np.float64]


class HandSimulation:
    """A compiled scene: the hand (and objects), the PD controller, the physics.

    Args:
        hand: the robot hand whose joint order commands use.
        spec: a ``mujoco.MjSpec`` from :func:`~respilot.sim.hand_model.build_hand_spec` (plus scene objects).
        params: the physics and controller parameters the spec was built with.
        name: what the model is called in errors (the task scene's name).
    """

    def __init__(self, hand: RobotHand, spec: Any, params: SimParameters | None = None, *, name: str = "hand") -> None:
        self.mujoco: Any = require_mujoco()
        self.hand = hand
        self.params = params if params is not None else SimParameters()
        self.name = name
        self.model = compile_spec(spec, name)
        self.data = self.mujoco.MjData(self.model)
        model = self.model
        try:
            joint_ids = [model.joint(joint).id for joint in hand.joint_names]
            self._actuators = np.array([model.actuator(MOTOR_PREFIX + joint).id for joint in hand.joint_names])
        except KeyError as error:
            raise SimulationError(f"the {name} model lacks a joint or motor of hand {hand.name!r}: {error}") from None
        self._qpos = np.array([model.jnt_qposadr[j] for j in joint_ids])
        self._dof = np.array([model.jnt_dofadr[j] for j in joint_ids])
        self._sites = np.array([model.site(keypoint_site(k)).id for k in hand.keypoint_names])
        self._palm_body = model.body(hand.description.palm_frame).id
        self.controller = PDController(self.params, hand.n_joints)
        self.torque_nm = np.zeros(hand.n_joints)
        self._initial_qpos = self.data.qpos.copy()
        warning = self.mujoco.mjtWarning
        self._bad_value_warnings = (warning.mjWARN_BADQPOS, warning.mjWARN_BADQVEL, warning.mjWARN_BADQACC)
        self._warnings_seen = 0

    # ------------------------------------------------------------------------------------------ state
    @property
    def time_s(self) -> float:
        return float(self.data.time)

    @property
    def q(self) -> NDArray[np.float64]:
        """Joint angles [rad] in the hand's declared order."""
        return self.data.qpos[self._qpos].copy()

    @property
    def qdot(self) -> NDArray[np.float64]:
        """Joint velocities [rad/s] in the hand's declared order."""
        return self.data.qvel[self._dof].copy()

    def reset(self, q_rad: NDArray[np.float64] | None = None) -> None:
        """Back to the scene's initial state, the hand at ``q_rad`` (zeros, clipped to the limits, by default)."""
        self.mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self._initial_qpos
        q0 = self.hand.clip(np.zeros(self.hand.n_joints) if q_rad is None else self.hand.check_configuration(q_rad))
        self.data.qpos[self._qpos] = q0
        self.torque_nm[:] = 0.0
        self._warnings_seen = 0
        self.mujoco.mj_forward(self.model, self.data)

    def keypoints_palm_m(self) -> NDArray[np.float64]:
        """The hand description's keypoints [m] in the palm frame, as :meth:`RobotHand.keypoint_positions` gives them."""
        rotation = self.data.xmat[self._palm_body].reshape(3, 3)
        return (self.data.site_xpos[self._sites] - self.data.xpos[self._palm_body]) @ rotation

    def keypoints_world_m(self) -> NDArray[np.float64]:
        return self.data.site_xpos[self._sites].copy()

    def body_pose(self, body: str) -> BodyPose:
        try:
            body_id = self.model.body(body).id
        except KeyError:
            names = [self.model.body(i).name for i in range(self.model.nbody)]
            raise UnknownNameError("body", body, names) from None
        return BodyPose(self.data.xpos[body_id].copy(), self.data.xquat[body_id].copy())

    # ------------------------------------------------------------------------------------------- step
    def step(self, q_target_rad: NDArray[np.float64]) -> None:
        """One control tick: PD torques toward ``q_target_rad`` (declared order), then the physics steps of a tick."""
        target = np.asarray(q_target_rad, dtype=np.float64)
        if target.shape != (self.hand.n_joints,) or not np.isfinite(target).all():
            raise SimulationError(f"{self.name}: refusing a joint target of shape {target.shape} or with non-finite values")
        bias = self.data.qfrc_bias[self._dof]
        self.torque_nm = self.controller.torque(target, self.data.qpos[self._qpos], self.data.qvel[self._dof], bias)
        self.data.ctrl[self._actuators] = self.torque_nm
        self.mujoco.mj_step(self.model, self.data, nstep=self.params.substeps)
        self._check()

    def _check(self) -> None:
        data = self.data
        # MuJoCo resets the state itself when it meets a bad value, and counts a warning: count them too
        warnings = sum(int(data.warning[w].number) for w in self._bad_value_warnings)
        if warnings > self._warnings_seen or not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            self._warnings_seen = warnings
            raise SimulationError(f"{self.name}: the physics went unstable at t={data.time:.3f} s (non-finite state)")
        if data.ncon:
            depth = -float(np.min(data.contact.dist[: data.ncon]))
            if depth > MAX_PENETRATION_M:
                k = int(np.argmin(data.contact.dist[: data.ncon]))
                contact = data.contact[k]
                bodies = (self.model.body(self.model.geom_bodyid[g]).name for g in (contact.geom1, contact.geom2))
                raise SimulationError(
                    f"{self.name}: the physics went unstable at t={data.time:.3f} s: "
                    f"{' and '.join(bodies)} interpenetrate by {1000 * depth:.1f} mm"
                )

    def contact_force_n(self, body: str) -> float:
        """Total normal contact force on a body [N] (summed over its contacts)."""
        body_id = self.model.body(body).id
        total = 0.0
        wrench = np.zeros(6)
        for k in range(self.data.ncon):
            contact = self.data.contact[k]
            if body_id in (self.model.geom_bodyid[contact.geom1], self.model.geom_bodyid[contact.geom2]):
                self.mujoco.mj_contactForce(self.model, self.data, k, wrench)
                total += abs(float(wrench[0]))
        return total
