"""The simulated hand: MuJoCo physics behind the control loop (optional extra ``respilot[sim]``).

Where it sits in the data path: after the controller. The loop's commands (the 300 Hz filtered target)
go to a :class:`~respilot.sim.sink.SimulationSink`, which runs the gravity-compensated PD torque
controller of :mod:`respilot.sim.control` on the simulated joints and steps the physics; the task scenes
(:mod:`respilot.sim.tasks`) add objects and score what happens to them. The hand's kinematics come from
the project's URDF and hand description (:mod:`respilot.sim.hand_model`), so the simulation and the
retargeters share one kinematic source.
"""

from __future__ import annotations

import os
from typing import Any

from respilot.errors import RespilotError

if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # headless: MuJoCo picks its offscreen GL backend when it is imported; EGL works without a display
    os.environ.setdefault("MUJOCO_GL", "egl")

__all__ = ["require_mujoco"]


def require_mujoco() -> Any:
    """Import MuJoCo, or say how to install it."""
    try:
        import mujoco
    except ImportError:
        raise RespilotError(
            "the simulation needs MuJoCo: pip install 'respilot[sim]' (or run `make demo` / `make test`, which install it)"
        ) from None
    return mujoco
