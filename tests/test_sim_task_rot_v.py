"""Rot V in simulation: the cube's scene at rest, the detector on hand-made traces, the scripted Res-GP run's score."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.hands.robot import RobotHand
from respilot.sim.run import build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.rot_v import CUBE_MASS_KG, CUBE_REST_Z_M, TASK, cube_motion

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 1.0
"""What the scripted Res-GP run scores (the cube turns about 81 deg, tilting at most about 15: see docs/simulation.md)."""


def quat_z(angle_rad: np.ndarray) -> np.ndarray:
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.stack([np.cos(a / 2), np.zeros_like(a), np.zeros_like(a), np.sin(a / 2)], axis=-1)


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, pv, qw, qv = p[..., :1], p[..., 1:], q[..., :1], q[..., 1:]
    return np.concatenate([pw * qw - np.sum(pv * qv, axis=-1, keepdims=True), pw * qv + qw * pv + np.cross(pv, qv)], axis=-1)


def make_trace(yaw_deg: np.ndarray, tilt_deg: np.ndarray | None = None, position_m: np.ndarray | None = None) -> TaskTrace:
    """A trace with only what the detector reads: times and the cube's poses (tilt about world x after the yaw)."""
    n = len(yaw_deg)
    tilt = np.zeros(n) if tilt_deg is None else np.asarray(tilt_deg)
    half = np.deg2rad(tilt) / 2
    q_tilt = np.stack([np.cos(half), np.sin(half), np.zeros(n), np.zeros(n)], axis=-1)
    quat = quat_mul(q_tilt, quat_z(np.deg2rad(yaw_deg)))
    position = np.tile([0.045, 0.0, CUBE_REST_Z_M], (n, 1)) if position_m is None else position_m
    trace = TaskTrace(("j",), (), ("cube",))
    trace.t = np.arange(n) / RATE_HZ
    trace.object_pose = {"cube": np.concatenate([position, quat], axis=1)}
    return trace


def ramp(start: float, end: float, seconds: float, hold_s: float = 1.0) -> np.ndarray:
    n = round(seconds * RATE_HZ)
    return np.concatenate([np.linspace(start, end, n), np.full(round(hold_s * RATE_HZ), end)])


def test_scene_compiles_and_the_cube_rests_on_the_palm(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    assert sim.model.body("cube").mass[0] == pytest.approx(CUBE_MASS_KG)
    before = sim.body_pose("cube")
    assert before.position_m[2] == pytest.approx(CUBE_REST_Z_M, abs=1e-3)  # lying on the palm, not sunk into it
    assert sim.data.ncon > 0 and -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 1e-3
    q0 = TASK.initial_q(allegro)
    for _ in range(60):
        sim.step(q0)
    after = sim.body_pose("cube")
    assert np.linalg.norm(after.position_m - before.position_m) < 1e-4
    assert np.abs(after.quaternion_wxyz - before.quaternion_wxyz).max() < 1e-3


def test_yaw_is_integrated_through_the_cubes_symmetry() -> None:
    # a 90 deg turn ends in an orientation equal to the start's up to the cube's symmetry; the integral still sees 90
    trace = make_trace(ramp(0.0, 90.0, 3.0))
    motion = cube_motion(trace.t, trace.object_pose["cube"])
    assert np.rad2deg(motion["yaw_rad"][-1]) == pytest.approx(90.0, abs=0.1)
    assert np.rad2deg(motion["tilt_rad"]).max() < 1e-6
    back = make_trace(np.concatenate([ramp(0.0, 90.0, 2.0, 0.2), ramp(90.0, 0.0, 2.0)]))
    assert np.rad2deg(cube_motion(back.t, back.object_pose["cube"])["yaw_rad"][-1]) == pytest.approx(0.0, abs=0.1)


def test_detector_success_half_and_failures() -> None:
    success = TASK.score(make_trace(ramp(0.0, -90.0, 3.0)))
    assert success.score == 1.0
    assert success.time_s is not None and 2.4 < success.time_s < 3.2  # within 20 deg of the target, then at rest

    yaw = ramp(0.0, 90.0, 3.0)
    tilt = np.zeros_like(yaw)
    tilt[300:600] = 40.0 * np.sin(np.linspace(0.0, np.pi, 300))  # tipped 40 deg on the way, back flat at the end
    half = TASK.score(make_trace(yaw, tilt))
    assert half.score == 0.5 and half.time_s is not None and "tilted" in half.reason

    short = TASK.score(make_trace(ramp(0.0, 45.0, 3.0)))
    assert short.score == 0.0 and short.time_s is None

    back_and_forth = TASK.score(make_trace(np.concatenate([ramp(0.0, 90.0, 2.0, 0.2), ramp(90.0, 0.0, 2.0)])))
    assert back_and_forth.score == 0.0

    yaw = ramp(0.0, 90.0, 3.0)
    falling = np.tile([0.045, 0.0, CUBE_REST_Z_M], (len(yaw), 1))
    falling[:, 1] = np.linspace(0.0, -0.12, len(yaw))  # slides off the ring-finger side
    falling[:, 2] -= np.clip(np.linspace(-0.05, 0.1, len(yaw)), 0.0, None)
    dropped = TASK.score(make_trace(yaw, position_m=falling))
    assert dropped.score == 0.0 and "not on the palm" in dropped.reason

    still_turning = TASK.score(make_trace(np.linspace(0.0, 95.0, 900)))  # within tolerance at the end but spinning
    assert still_turning.score == 0.0


@pytest.fixture(scope="module")
def resgp_run(allegro: RobotHand):  # type: ignore[no-untyped-def]
    calibration = task_calibration(allegro)
    return run_task(get_task("rot_v"), task_pipeline("resgp", allegro, calibration), method="resgp")


def test_scripted_resgp_run_scores_as_measured(resgp_run) -> None:  # type: ignore[no-untyped-def]
    assert TASK.script().fingers_used() == ("index",)  # the operator uses a constraint
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE
    assert TASK.score(resgp_run.trace) == resgp_run.score  # the detector is a function of the trace
    yaw_deg = np.rad2deg(cube_motion(resgp_run.trace.t, resgp_run.trace.object_pose["cube"])["yaw_rad"][-1])
    assert -95.0 < yaw_deg < -70.0  # the cube turns clockwise, within the 90 +- 20 deg the detector asks
    assert resgp_run.score.time_s is not None and 5.0 < resgp_run.score.time_s < TASK.script().duration_s
