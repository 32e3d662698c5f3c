"""A simulated run on disk: what was commanded, what the physics did, and the task's score (.npz, atomic).

The file holds the command recording's arrays under the same names (``t``, ``q``, ``q_c``, ``status``,
``joint_names``, ``constrained``, ``constrained_fingers``: :func:`respilot.pipeline.sinks.load_command_recording`
reads it) plus the simulated joints ``q_sim`` [rad], the PD torques ``torque`` [N m], the objects' poses
``object_pose`` (O, T, 7: position [m] and quaternion w, x, y, z in the world) named by ``objects``, the
keypoints ``keypoints_world`` (T, K, 3) [m] named by ``keypoint_names``, and the verdict: ``task``,
``method``, ``score``, ``score_time_s`` (NaN when it did not score), ``score_reason`` and ``error`` (why the
physics stopped, or empty).
"""

from __future__ import annotations

from pathlib import Path
from typing import IO, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.io.atomic import write_atomic
from respilot.sim.run import TaskRun

__all__ = ["SimRecord", "load_sim_record", "save_sim_record"]


def save_sim_record(run: TaskRun, path: str | Path, *, keypoint_names: tuple[str, ...] = (), time_offset_s: float = 0.0) -> None:
    """Write ``run`` to ``path`` (.npz) atomically: a crash leaves the previous file or none, never half of one."""
    trace = run.trace
    poses = np.stack([trace.object_pose[name] for name in trace.objects]) if trace.objects else np.zeros((0, len(trace.t), 7))

    def write(file: IO[bytes]) -> None:
        np.savez(
            file,
            t=np.asarray(trace.t) + time_offset_s,
            q=trace.q_command,
            q_c=trace.q_c,
            q_sim=trace.q_sim,
            torque=trace.torque,
            status=trace.status,
            joint_names=np.array(trace.joint_names),
            constrained=trace.constrained,
            constrained_fingers=np.array(trace.fingers, dtype=str),
            objects=np.array(trace.objects, dtype=str),
            object_pose=poses,
            keypoints_world=trace.fingertips_world,
            keypoint_names=np.array(keypoint_names, dtype=str),
            task=np.array(run.task),
            method=np.array(run.method),
            score=np.array(run.score.score),
            score_time_s=np.array(np.nan if run.score.time_s is None else run.score.time_s),
            score_reason=np.array(run.score.reason),
            error=np.array(trace.error),
        )

    write_atomic(path, write)


class SimRecord(NamedTuple):
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    q_sim: NDArray[np.float64]
    object_pose: dict[str, NDArray[np.float64]]
    task: str
    method: str
    score: float
    score_time_s: float | None
    score_reason: str
    error: str


def load_sim_record(path: str | Path) -> SimRecord:
    """Read a file written by :func:`save_sim_record`."""
    with np.load(path, allow_pickle=False) as archive:
        objects = [str(name) for name in archive["objects"]]
        time_s = float(archive["score_time_s"])
        return SimRecord(
            archive["t"],
            archive["q"],
            archive["q_sim"],
            {name: archive["object_pose"][i] for i, name in enumerate(objects)},
            str(archive["task"]),
            str(archive["method"]),
            float(archive["score"]),
            None if np.isnan(time_s) else time_s,
            str(archive["score_reason"]),
            str(archive["error"]),
        )
