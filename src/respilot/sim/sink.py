"""The simulated hand as the control loop's command sink, and the trace it records.

Each command the loop writes (one per control tick) is stepped into the simulation
(:meth:`~respilot.sim.simulation.HandSimulation.step`: PD torques, then the physics of one tick) and
recorded with the simulated state: the command, the q_c it was filtered from, the simulated joints and
torques, the scene's object poses, the fingertip positions and R_c. Observers (a video recorder, a
viewer) see the simulation after each tick. If the physics goes unstable the error is recorded and the
run ends (:class:`~respilot.errors.RunStopped`) with the trace up to that tick intact.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.errors import RunStopped, SimulationError
from respilot.pipeline.controller import Command
from respilot.sim.simulation import HandSimulation

__all__ = ["SimulationSink", "TaskTrace"]


def _empty() -> NDArray[np.float64]:
    return np.zeros(0)


@dataclass
class TaskTrace:
    """Per control tick of a simulated run.

    Attributes:
        joint_names, fingers, objects: what the columns are.
        t: (T,) [s] control time of each tick.
        q_command: (T, n) [rad] the command (the filtered target the PD tracks).
        q_c: (T, n) [rad] the desired configuration the filter moved toward (NaN before the first).
        q_sim: (T, n) [rad] the simulated joint angles after the tick.
        torque: (T, n) [N m] the PD torques of the tick.
        constrained: (T, F) which fingers were in R_c.
        status: (T,) each command's status.
        object_pose: per object, (T, 7) position [m] and quaternion (w, x, y, z) in the world.
        fingertips_world: (T, K, 3) [m] the hand description's keypoints in the world.
        error: why the physics stopped, or "".
    """

    joint_names: tuple[str, ...]
    fingers: tuple[str, ...]
    objects: tuple[str, ...]
    t: NDArray[np.float64] = field(default_factory=_empty)
    q_command: NDArray[np.float64] = field(default_factory=_empty)
    q_c: NDArray[np.float64] = field(default_factory=_empty)
    q_sim: NDArray[np.float64] = field(default_factory=_empty)
    torque: NDArray[np.float64] = field(default_factory=_empty)
    constrained: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    status: NDArray[np.str_] = field(default_factory=lambda: np.zeros(0, dtype=np.str_))
    object_pose: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    fingertips_world: NDArray[np.float64] = field(default_factory=_empty)
    error: str = ""


class _Rows:
    """The trace while it is recorded: a list per field."""

    def __init__(self, objects: tuple[str, ...]) -> None:
        self.t: list[float] = []
        self.q_command: list[NDArray[np.float64]] = []
        self.q_c: list[NDArray[np.float64]] = []
        self.q_sim: list[NDArray[np.float64]] = []
        self.torque: list[NDArray[np.float64]] = []
        self.constrained: list[list[bool]] = []
        self.status: list[str] = []
        self.object_pose: dict[str, list[NDArray[np.float64]]] = {name: [] for name in objects}
        self.keypoints: list[NDArray[np.float64]] = []


class SimulationSink:
    """Commands in, simulated physics stepped and recorded (a :class:`~respilot.pipeline.sinks.CommandSink`)."""

    def __init__(
        self,
        simulation: HandSimulation,
        objects: Sequence[str] = (),
        *,
        fingers: Sequence[str] = (),
        observers: Sequence[Callable[[HandSimulation, Command], None]] = (),
    ) -> None:
        self.simulation = simulation
        self.observers = tuple(observers)
        self.joint_names = simulation.hand.joint_names
        self.fingers = tuple(fingers)
        self.objects = tuple(objects)
        self.error = ""
        self._bodies = []
        for name in objects:
            simulation.body_pose(name)  # unknown object names fail here, before the run
            self._bodies.append(simulation.model.body(name).id)
        self._rows = _Rows(self.objects)
        self._nan = np.full(simulation.hand.n_joints, np.nan)

    def write(self, command: Command) -> None:
        sim, rows = self.simulation, self._rows
        try:
            sim.step(command.q)
        except SimulationError as error:
            self.error = str(error)
            raise RunStopped(str(error)) from error
        rows.t.append(command.time_s)
        rows.q_command.append(np.array(command.q, dtype=np.float64))
        rows.q_c.append(self._nan if command.q_c is None else np.array(command.q_c, dtype=np.float64))
        rows.q_sim.append(sim.q)
        rows.torque.append(sim.torque_nm.copy())
        rows.constrained.append([f in command.constrained for f in self.fingers])
        rows.status.append(str(command.status))
        data = sim.data
        for name, body in zip(self.objects, self._bodies, strict=True):
            rows.object_pose[name].append(np.concatenate([data.xpos[body], data.xquat[body]]))
        rows.keypoints.append(sim.keypoints_world_m())
        for observer in self.observers:
            observer(sim, command)

    @property
    def trace(self) -> TaskTrace:
        """What was recorded so far, as arrays."""
        rows, n, k = self._rows, len(self.joint_names), len(self.simulation.hand.keypoint_names)
        return TaskTrace(
            self.joint_names,
            self.fingers,
            self.objects,
            np.asarray(rows.t, dtype=np.float64),
            np.asarray(rows.q_command, dtype=np.float64).reshape(-1, n),
            np.asarray(rows.q_c, dtype=np.float64).reshape(-1, n),
            np.asarray(rows.q_sim, dtype=np.float64).reshape(-1, n),
            np.asarray(rows.torque, dtype=np.float64).reshape(-1, n),
            np.asarray(rows.constrained, dtype=bool).reshape(-1, len(self.fingers)),
            np.asarray(rows.status, dtype=np.str_),
            {name: np.asarray(rows.object_pose[name], dtype=np.float64).reshape(-1, 7) for name in self.objects},
            np.asarray(rows.keypoints, dtype=np.float64).reshape(-1, k, 3),
            self.error,
        )

    def close(self) -> None:
        pass
