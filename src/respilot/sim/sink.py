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


@dataclass
class TaskTrace:
    """Per control tick of a simulated run (arrays after :meth:`arrays`; lists while recording).

    Attributes:
        joint_names, fingers, objects: what the columns are.
        t: [s] control time of each tick.
        q_command: [rad] the command (the filtered target the PD tracks).
        q_c: [rad] the desired configuration the filter moved toward (NaN before the first).
        q_sim: [rad] the simulated joint angles after the tick.
        torque: [N m] the PD torques of the tick.
        constrained: which fingers were in R_c.
        status: each command's status.
        object_pose: per object, (T, 7) position [m] and quaternion (w, x, y, z) in the world.
        fingertips_world: (T, K, 3) [m] the hand description's keypoints in the world.
        error: why the physics stopped, or "".
    """

    joint_names: tuple[str, ...]
    fingers: tuple[str, ...]
    objects: tuple[str, ...]
    t: list[float] | NDArray[np.float64] = field(default_factory=list)
    q_command: list[NDArray[np.float64]] | NDArray[np.float64] = field(default_factory=list)
    q_c: list[NDArray[np.float64]] | NDArray[np.float64] = field(default_factory=list)
    q_sim: list[NDArray[np.float64]] | NDArray[np.float64] = field(default_factory=list)
    torque: list[NDArray[np.float64]] | NDArray[np.float64] = field(default_factory=list)
    constrained: list[list[bool]] | NDArray[np.bool_] = field(default_factory=list)
    status: list[str] | NDArray[np.str_] = field(default_factory=list)
    object_pose: dict[str, list[NDArray[np.float64]] | NDArray[np.float64]] = field(default_factory=dict)
    fingertips_world: list[NDArray[np.float64]] | NDArray[np.float64] = field(default_factory=list)
    error: str = ""

    def arrays(self) -> TaskTrace:
        """The same trace with numpy arrays (call once recording is over)."""
        n, k = len(self.joint_names), len(self.fingertips_world[0]) if len(self.fingertips_world) else 0
        return TaskTrace(
            self.joint_names,
            self.fingers,
            self.objects,
            np.asarray(self.t, dtype=np.float64),
            np.asarray(self.q_command, dtype=np.float64).reshape(-1, n),
            np.asarray(self.q_c, dtype=np.float64).reshape(-1, n),
            np.asarray(self.q_sim, dtype=np.float64).reshape(-1, n),
            np.asarray(self.torque, dtype=np.float64).reshape(-1, n),
            np.asarray(self.constrained, dtype=bool).reshape(-1, len(self.fingers)),
            np.asarray(self.status, dtype=np.str_),
            {name: np.asarray(self.object_pose[name], dtype=np.float64).reshape(-1, 7) for name in self.objects},
            np.asarray(self.fingertips_world, dtype=np.float64).reshape(-1, k, 3),
            self.error,
        )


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
        self.trace = TaskTrace(simulation.hand.joint_names, tuple(fingers), tuple(objects))
        for name in objects:
            simulation.body_pose(name)  # unknown object names fail here, before the run
            self.trace.object_pose[name] = []
        self._nan = np.full(simulation.hand.n_joints, np.nan)

    def write(self, command: Command) -> None:
        sim, trace = self.simulation, self.trace
        try:
            sim.step(command.q)
        except SimulationError as error:
            trace.error = str(error)
            raise RunStopped(str(error)) from error
        assert isinstance(trace.t, list)
        trace.t.append(command.time_s)
        trace.q_command.append(np.asarray(command.q, dtype=np.float64).copy())  # type: ignore[union-attr]
        trace.q_c.append(self._nan if command.q_c is None else np.asarray(command.q_c).copy())  # type: ignore[union-attr]
        trace.q_sim.append(sim.q)  # type: ignore[union-attr]
        trace.torque.append(sim.torque_nm.copy())  # type: ignore[union-attr]
        trace.constrained.append([f in command.constrained for f in trace.fingers])  # type: ignore[union-attr]
        trace.status.append(str(command.status))  # type: ignore[union-attr]
        for name in trace.objects:
            pose = sim.body_pose(name)
            trace.object_pose[name].append(np.concatenate([pose.position_m, pose.quaternion_wxyz]))  # type: ignore[union-attr]
        trace.fingertips_world.append(sim.keypoints_world_m())  # type: ignore[union-attr]
        for observer in self.observers:
            observer(sim, command)

    def close(self) -> None:
        pass
