"""The simulated hand's physical parameters and the low-level controller's gains, each with its source.

Kinematics, link masses and collision primitives come from the project's URDF (one kinematic source for
the retargeters and the simulation). What a URDF does not carry is set here:

- ``torque_limit_nm`` 0.7 N m per joint: the Allegro Hand's rated maximum joint torque in Wonik's
  specification (the URDF's ``effort="10"`` is in the vendor driver's units, not N m).
- ``kp_nm_per_rad`` 3.0 and ``kd_nms_per_rad`` 0.1: a stiff position servo for 12-50 g finger links that
  still lets the operator set grasp force by moving the set point (0.1 rad into an object gives 0.3 N m,
  about 5 N at a 6 cm lever). Estimates, documented in ``docs/simulation.md``.
- ``joint_damping_nms_per_rad`` 0.05 and ``armature_kgm2`` 0.001: the geared motors' viscous loss and
  reflected rotor inertia, estimates (the vendor publishes neither); the armature also keeps the light
  links stable at 1 kHz-class time steps.
- ``fingertip_friction`` 1.0 (rubber tips; the paper's hand wore Xela tactile skins, also rubber-like),
  ``link_friction`` 0.5 (plastic link shells); torsional 0.005 m and rolling 1e-4 m on the fingertips,
  so a pinch can resist twisting as a soft pad does.
- ``physics_rate_hz`` 1200: four physics steps per 300 Hz control tick (1 kHz or finer).
- ``noslip_iterations`` 0 (MuJoCo's default): its soft contacts let a firmly held object creep (a pinched
  82 g screwdriver slides about 3.7 mm/s); 5 iterations of the no-slip pass enforce static friction as real
  contacts have it (0.01 mm/s) at about 2.5 times the cost of a physics step in contact. The task scripts were
  practised with the default; with the pass, held objects stick harder (a loosened Pivot grasp no longer
  lets the screwdriver swing down), so the scripts would need practising again.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from respilot.errors import ConfigError

__all__ = ["SimParameters"]


@dataclass(frozen=True)
class SimParameters:
    """Physics and low-level control of the simulated hand (see the module docstring for the sources)."""

    control_rate_hz: float = 300.0
    physics_rate_hz: float = 1200.0
    kp_nm_per_rad: float = 3.0
    kd_nms_per_rad: float = 0.1
    torque_limit_nm: float = 0.7
    joint_damping_nms_per_rad: float = 0.05
    armature_kgm2: float = 0.001
    fingertip_friction: float = 1.0
    link_friction: float = 0.5
    torsional_friction_m: float = 0.005
    rolling_friction_m: float = 1e-4
    gravity_compensation: bool = True
    noslip_iterations: int = 0

    def __post_init__(self) -> None:
        for name in ("control_rate_hz", "physics_rate_hz", "kp_nm_per_rad", "torque_limit_nm", "armature_kgm2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"SimParameters.{name} must be positive, got {value}")
        for name in ("kd_nms_per_rad", "joint_damping_nms_per_rad", "fingertip_friction", "link_friction"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"SimParameters.{name} must be non-negative, got {value}")
        if self.noslip_iterations < 0:
            raise ConfigError(f"SimParameters.noslip_iterations must be >= 0, got {self.noslip_iterations}")
        ratio = self.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                f"physics_rate_hz ({self.physics_rate_hz:g}) must be a whole multiple of "
                f"control_rate_hz ({self.control_rate_hz:g})"
            )

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return round(self.physics_rate_hz / self.control_rate_hz)

    @property
    def timestep_s(self) -> float:
        return 1.0 / self.physics_rate_hz
