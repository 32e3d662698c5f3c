"""Wrench in simulation: the scene at rest, the detector on hand-made traces, the scripted Res-GP run's score."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.hands.robot import RobotHand
from respilot.sim.run import build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.wrench import (
    HANDLE_MASS_KG,
    HANDLE_RADIUS_M,
    HEAD_MASS_KG,
    TASK,
    WRENCH_POSITION_M,
    WRENCH_YAW_RAD,
    clearance_m,
)

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 1.0
"""What the scripted Res-GP run scores (lifted about 45 mm, held in a four-finger grasp: see docs/simulation.md)."""

QUAT = np.array([np.cos(WRENCH_YAW_RAD / 2), 0.0, 0.0, np.sin(WRENCH_YAW_RAD / 2)])
AXIS = np.array([np.cos(WRENCH_YAW_RAD), np.sin(WRENCH_YAW_RAD), 0.0])
REST = np.array(WRENCH_POSITION_M)


def make_trace(height_m: np.ndarray, q: np.ndarray, tip_offsets_m: dict[int, np.ndarray]) -> TaskTrace:
    """A trace of the wrench raised by ``height_m`` (T,), the joints ``q`` (T, 16) and fingertips at offsets from
    the handle's centre (keypoint index -> (3,) offset; the rest far away)."""
    n = len(height_m)
    position = np.tile(REST, (n, 1))
    position[:, 2] += height_m
    tips = np.full((n, 6, 3), 1.0)
    for k, offset in tip_offsets_m.items():
        tips[:, k] = position + offset
    trace = TaskTrace(tuple(f"j{i}" for i in range(16)), ("index", "middle", "ring"), ("wrench",))
    trace.t = np.arange(n) / RATE_HZ
    trace.object_pose = {"wrench": np.concatenate([position, np.tile(QUAT, (n, 1))], axis=1)}
    trace.q_sim = q
    trace.fingertips_world = tips
    return trace


def lift_profile(top_m: float, seconds: float = 2.0, hold_s: float = 1.0) -> np.ndarray:
    return np.concatenate([np.linspace(0.0, top_m, round(seconds * RATE_HZ)), np.full(round(hold_s * RATE_HZ), top_m)])


def curled(n: int, fingers: tuple[int, ...]) -> np.ndarray:
    q = np.zeros((n, 16))
    for f in fingers:  # MCP, PIP, DIP of index (0), middle (1), ring (2)
        q[:, 4 * f + 1 : 4 * f + 4] = (1.2, 1.1, 0.9)
    return q


SIDE = np.array([1.0, 0.0, 0.0])  # across the handle (the handle runs along world y)
BELOW = np.array([0.0, 0.0, -1.0])
TOUCH_M = HANDLE_RADIUS_M + 0.012


def test_scene_compiles_and_the_wrench_rests_on_the_table(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    assert sim.model.body("wrench").mass[0] == pytest.approx(HANDLE_MASS_KG + HEAD_MASS_KG)
    before = sim.body_pose("wrench")
    pose = np.concatenate([before.position_m, before.quaternion_wxyz])
    assert abs(float(clearance_m(pose)[0])) < 1e-3  # lying on the table, not sunk into it, not floating
    assert -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 1e-3
    q0 = TASK.initial_q(allegro)
    for _ in range(60):
        sim.step(q0)
    after = sim.body_pose("wrench")
    assert np.linalg.norm(after.position_m - before.position_m) < 1e-4
    assert np.abs(after.quaternion_wxyz - before.quaternion_wxyz).max() < 1e-3


def test_detector_success_half_and_failures() -> None:
    height = lift_profile(0.045)
    n = len(height)
    wrapped_tips = {2: -TOUCH_M * SIDE, 3: TOUCH_M * BELOW + 0.03 * AXIS, 4: TOUCH_M * BELOW, 5: TOUCH_M * BELOW - 0.03 * AXIS}
    success = TASK.score(make_trace(height, curled(n, (0, 1, 2)), wrapped_tips))
    assert success.score == 1.0
    assert success.time_s is not None and 1.25 < success.time_s < 1.4  # from when it is 30 mm up (2 s to 45 mm)

    pinch_tips = {2: -TOUCH_M * SIDE, 4: TOUCH_M * SIDE}
    pinch = TASK.score(make_trace(height, curled(n, ()), pinch_tips))
    assert pinch.score == 0.5 and "not in a power grasp" in pinch.reason

    back_down = np.concatenate([height, np.linspace(0.045, 0.0, 300), np.zeros(300)])
    touching = TASK.score(make_trace(back_down, curled(len(back_down), (0, 1, 2)), wrapped_tips))
    assert touching.score == 0.5 and "touching the table" in touching.reason

    low = TASK.score(make_trace(lift_profile(0.02), curled(n, (0, 1, 2)), wrapped_tips))
    assert low.score == 0.0 and low.time_s is None and "never lifted" in low.reason

    falling = np.concatenate([height, np.linspace(0.045, 0.0, 60), np.zeros(240)])
    dropped = TASK.score(make_trace(falling, curled(len(falling), ()), {}))
    assert dropped.score == 0.0 and "dropped" in dropped.reason


@pytest.fixture(scope="module")
def resgp_run(allegro: RobotHand):  # type: ignore[no-untyped-def]
    calibration = task_calibration(allegro)
    return run_task(get_task("wrench"), task_pipeline("resgp", allegro, calibration), method="resgp")


def test_scripted_resgp_run_scores_as_measured(resgp_run) -> None:  # type: ignore[no-untyped-def]
    assert TASK.script().fingers_used() == ("middle",)  # the operator uses a constraint
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE
    assert TASK.score(resgp_run.trace) == resgp_run.score  # the detector is a function of the trace
    clearance = clearance_m(resgp_run.trace.object_pose["wrench"])
    assert clearance[0] < 1e-3 < 0.03 < clearance.max()  # from the table to clear of it
