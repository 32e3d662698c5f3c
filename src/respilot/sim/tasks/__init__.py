"""The paper's six end-to-end tasks in simulation (section 5.1): scenes, scripted operators, detectors.

``rot_h`` (lift a cube off the palm, turn it 180 deg about a horizontal axis, put it back), ``rot_v``
(turn the cube 90 deg about the vertical axis), ``p_to_q`` (screwdriver from the palm to a quadpod grasp),
``wrench`` (pinch a wrench on a table, lift it, change to a power grasp), ``card`` (slide a card over a
table edge and pinch it), ``pivot`` (hold a screwdriver with four fingers, loosen until it points down).
"""

from __future__ import annotations

import importlib

from respilot.errors import UnknownNameError
from respilot.sim.tasks.base import Task, TaskScore

__all__ = ["TASK_NAMES", "Task", "TaskScore", "get_task"]

TASK_NAMES: tuple[str, ...] = ("rot_h", "rot_v", "p_to_q", "wrench", "card", "pivot")
"""The tasks in the paper's order."""

_MODULES = {name: f"respilot.sim.tasks.{name}" for name in TASK_NAMES}


def get_task(name: str) -> Task:
    """The task called ``name`` (one of :data:`TASK_NAMES`)."""
    if name not in _MODULES:
        raise UnknownNameError("task scene", name, TASK_NAMES)
    module = importlib.import_module(_MODULES[name])
    task: Task = module.TASK
    return task
