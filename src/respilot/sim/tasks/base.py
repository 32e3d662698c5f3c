"""What a task is: a scene (the hand's mounting and the objects), a scripted operator, and a detector.

A :class:`Task` builds its objects into the hand's MuJoCo spec with their real sizes, masses and
friction (each task module documents its numbers), says where the hand starts, gives the script an
operator practised for it (:mod:`respilot.sim.script`), and scores a finished run with the paper's rule
(:class:`TaskScore`): 1 for success, 0.5 when the final state is reached but a task constraint was
violated (a documented tolerance), 0 otherwise, and the completion time when it scored.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.hands.robot import RobotHand
from respilot.sim.hand_model import Mounting
from respilot.sim.script import OperatorScript
from respilot.sim.sink import TaskTrace

__all__ = [
    "Task",
    "TaskScore",
    "add_box",
    "add_free_body",
    "quat_angle_rad",
    "quat_rotate",
    "relative_rotation_axis_angle",
]


@dataclass(frozen=True)
class TaskScore:
    """The paper's scoring of one attempt.

    Attributes:
        score: 1 (success), 0.5 (final state reached, a task constraint violated) or 0.
        time_s: when the final state was first reached (script time), None when the score is 0.
        reason: what the detector saw, in words.
    """

    score: float
    time_s: float | None
    reason: str


class Task(ABC):
    """One of the paper's end-to-end tasks in simulation."""

    name: str
    title: str
    mounting: str
    objects: tuple[str, ...]
    settle_s: float = 0.5
    """Physics run with the hand holding its start configuration before the operator starts (objects come to rest)."""

    @abstractmethod
    def build_scene(self, spec: Any, hand: RobotHand, mount: Mounting) -> None:
        """Add the task's objects (and table) to the hand's spec."""

    def initial_q(self, hand: RobotHand) -> NDArray[np.float64]:
        """The hand's configuration when the run starts (the script's first pose should match it)."""
        return hand.clip(np.zeros(hand.n_joints))

    def settle_q(self, hand: RobotHand) -> NDArray[np.float64]:
        """The set point the hand holds while the scene settles (default: its start configuration; a task that
        starts with an object held squeezes it by setting this a little inside the object)."""
        return self.initial_q(hand)

    @abstractmethod
    def script(self) -> OperatorScript:
        """The operator's practised script for this task."""

    @abstractmethod
    def score(self, trace: TaskTrace) -> TaskScore:
        """Score a finished run."""


# ----------------------------------------------------------------------------------------- scene helpers
def add_free_body(
    spec: Any,
    name: str,
    position_m: NDArray[np.float64] | tuple[float, float, float],
    *,
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
) -> Any:
    """A body with a free joint at ``position_m`` in the world (add its geoms to the returned body)."""
    body = spec.worldbody.add_body(name=name, pos=list(map(float, position_m)), quat=list(quat_wxyz))
    body.add_freejoint(name=f"{name}_free")
    return body


def add_box(
    body: Any,
    half_size_m: tuple[float, float, float],
    *,
    mass_kg: float | None = None,
    friction: float = 0.8,
    position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    rgba: tuple[float, float, float, float] = (0.8, 0.4, 0.2, 1.0),
    name: str | None = None,
) -> Any:
    """A box geom on ``body`` (``mass_kg`` sets its mass; otherwise the geom has none, as for static geometry)."""
    import mujoco

    kwargs: dict[str, Any] = {
        "type": mujoco.mjtGeom.mjGEOM_BOX,
        "size": list(half_size_m),
        "pos": list(position_m),
        "friction": [friction, 0.005, 1e-4],
        "condim": 4,
        "rgba": list(rgba),
    }
    if name is not None:
        kwargs["name"] = name
    if mass_kg is not None:
        kwargs["mass"] = mass_kg
    return body.add_geom(**kwargs)


# ------------------------------------------------------------------------------------------ rotations
def quat_rotate(quat_wxyz: NDArray[np.float64], vector: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate ``vector`` (..., 3) by unit quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    w, u = q[..., :1], q[..., 1:]
    v = np.asarray(vector, dtype=np.float64)
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


def relative_rotation_axis_angle(
    quat_from: NDArray[np.float64], quat_to: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The world-frame rotation taking ``quat_from`` to ``quat_to``: unit axes (..., 3) and angles [rad] (...,) in [0, pi]."""
    a, b = np.asarray(quat_from, dtype=np.float64), np.asarray(quat_to, dtype=np.float64)
    # r = b * conj(a)
    aw, av = a[..., 0], -a[..., 1:]
    bw, bv = b[..., 0], b[..., 1:]
    w = bw * aw - np.sum(bv * av, axis=-1)
    v = bw[..., None] * av + aw[..., None] * bv + np.cross(bv, av)
    sign = np.where(w < 0, -1.0, 1.0)
    w, v = w * sign, v * sign[..., None]
    norm = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(norm, w)
    axis = np.where(norm[..., None] > 1e-12, v / np.maximum(norm, 1e-12)[..., None], np.array([0.0, 0.0, 1.0]))
    return axis, angle


def quat_angle_rad(quat_from: NDArray[np.float64], quat_to: NDArray[np.float64]) -> NDArray[np.float64]:
    """The angle [rad] of the rotation between two orientations."""
    return relative_rotation_axis_angle(quat_from, quat_to)[1]
