"""Rot H in simulation: the cube's scene at rest, the detector on hand-made traces, the scripted Res-GP run's score."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.hands.robot import RobotHand
from respilot.sim.run import build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.rot_h import TASK, lowest_corner_z_m
from respilot.sim.tasks.rot_v import CUBE_HALF_SIZE_M, CUBE_REST_Z_M, PALM_FACE_Z_M, cube_motion

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 0.0
"""What the scripted Res-GP run scores (the cube is lifted, tilted and put back nearly upright: see docs/simulation.md)."""


def quat_axis(axis: tuple[float, float, float], angle_rad: np.ndarray) -> np.ndarray:
    a = np.asarray(angle_rad, dtype=np.float64)[:, None] / 2
    return np.concatenate([np.cos(a), np.sin(a) * np.asarray(axis, dtype=np.float64)], axis=1)


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, pv, qw, qv = p[..., :1], p[..., 1:], q[..., :1], q[..., 1:]
    return np.concatenate([pw * qw - np.sum(pv * qv, axis=-1, keepdims=True), pw * qv + qw * pv + np.cross(pv, qv)], axis=-1)


def smooth(start: float, end: float, seconds: float, hold_s: float = 1.0) -> np.ndarray:
    s = np.linspace(0.0, 1.0, round(seconds * RATE_HZ))
    w = s**3 * (10 - 15 * s + 6 * s**2)
    return np.concatenate([start + (end - start) * w, np.full(round(hold_s * RATE_HZ), end)])


def make_trace(flip_deg: np.ndarray, yaw_deg: np.ndarray | None = None, lift_m: np.ndarray | None = None) -> TaskTrace:
    """The cube turned about world y by ``flip_deg`` (then about world z by ``yaw_deg``), raised by ``lift_m``."""
    n = len(flip_deg)
    yaw = np.zeros(n) if yaw_deg is None else np.asarray(yaw_deg)
    quat = quat_mul(quat_axis((0.0, 0.0, 1.0), np.deg2rad(yaw)), quat_axis((0.0, 1.0, 0.0), np.deg2rad(flip_deg)))
    position = np.tile([0.045, 0.0, CUBE_REST_Z_M], (n, 1))
    if lift_m is not None:
        position[:, 2] += lift_m
    trace = TaskTrace(("j",), (), ("cube",))
    trace.t = np.arange(n) / RATE_HZ
    trace.object_pose = {"cube": np.concatenate([position, quat], axis=1)}
    return trace


def lift_profile(n: int) -> np.ndarray:
    """2 cm up while turning (the turn takes the first 3 s of ``n`` ticks), down again before the end."""
    s = np.clip(np.arange(n) / (3.0 * RATE_HZ), 0.0, 1.0)
    return 0.02 * np.sin(np.pi * s)


def test_scene_compiles_and_the_cube_rests_on_the_palm(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    before = sim.body_pose("cube")
    assert before.position_m[2] == pytest.approx(CUBE_REST_Z_M, abs=1e-3)
    assert -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 1e-3
    q0 = TASK.initial_q(allegro)
    for _ in range(60):
        sim.step(q0)
    assert np.linalg.norm(sim.body_pose("cube").position_m - before.position_m) < 1e-4
    corner = lowest_corner_z_m(np.concatenate([before.position_m, before.quaternion_wxyz])[None])[0]
    assert corner == pytest.approx(PALM_FACE_Z_M, abs=1e-3)


def test_detector_success_half_and_failures() -> None:
    flip = smooth(0.0, 180.0, 3.0)
    lifted = TASK.score(make_trace(flip, lift_m=lift_profile(len(flip))))
    assert lifted.score == 1.0 and "lifted clear" in lifted.reason
    assert lifted.time_s is not None and 2.0 < lifted.time_s < 3.2

    # a cube turned over about a horizontal axis that also turned 60 deg about the vertical
    twisted = TASK.score(make_trace(flip, yaw_deg=smooth(0.0, 60.0, 3.0), lift_m=lift_profile(len(flip))))
    assert twisted.score == 0.5 and "about the vertical" in twisted.reason and twisted.time_s is not None

    on_its_side = TASK.score(make_trace(smooth(0.0, 90.0, 3.0)))
    assert on_its_side.score == 0.0 and on_its_side.time_s is None

    untouched = TASK.score(make_trace(np.zeros(900)))
    assert untouched.score == 0.0

    fall = np.clip(np.linspace(-0.1, 0.3, len(flip)), 0.0, None)  # turned over, then falls past the palm
    dropped = make_trace(flip, lift_m=-fall)
    assert TASK.score(dropped).score == 0.0 and "not on the palm" in TASK.score(dropped).reason


def test_flip_without_lift_is_scored_and_said() -> None:
    # a cube tumbled over on the palm: its centre rises as it stands on an edge, its lowest corner stays on the palm
    flip = smooth(0.0, 180.0, 3.0)
    angle = np.deg2rad(flip)
    on_edge = CUBE_HALF_SIZE_M * (np.abs(np.cos(angle)) + np.abs(np.sin(angle)) - 1.0)
    trace = make_trace(flip, lift_m=on_edge)
    assert np.abs(lowest_corner_z_m(trace.object_pose["cube"]) - PALM_FACE_Z_M).max() < 1e-9
    verdict = TASK.score(trace)
    assert verdict.score == 1.0 and "never lifted" in verdict.reason


@pytest.fixture(scope="module")
def resgp_run(allegro: RobotHand):  # type: ignore[no-untyped-def]
    calibration = task_calibration(allegro)
    return run_task(get_task("rot_h"), task_pipeline("resgp", allegro, calibration), method="resgp")


def test_scripted_resgp_run_scores_as_measured(resgp_run) -> None:  # type: ignore[no-untyped-def]
    assert TASK.script().fingers_used() == ("ring",)
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE
    assert TASK.score(resgp_run.trace) == resgp_run.score
    poses = resgp_run.trace.object_pose["cube"]
    assert "lifted clear" in resgp_run.score.reason  # the pinch lifts the cube off the palm
    tilt_deg = np.rad2deg(cube_motion(resgp_run.trace.t, poses)["tilt_rad"][-1])
    # The pinch lifts and tilts the cube, which is put back upright: the half flip the script was practised for
    # came from the plain HKVM base's ring abduction jumping to its mirrored optimum at the release (preset
    # hkvm_plain); respilot's HKVM does not jump (docs/simulation.md, Rot H).
    assert tilt_deg < 20.0
