"""Pivot in simulation: the held screwdriver after settling, the detector on hand-made traces, the scripted Res-GP run's score."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.hands.robot import RobotHand
from respilot.sim.run import build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.p_to_q import COM_OFFSET_M, SCREWDRIVER_MASS_KG, TIP_RADIUS_M, quat_z_to
from respilot.sim.tasks.pivot import TASK, pivot_motion

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 1.0
"""What the scripted Res-GP run scores (see docs/simulation.md)."""
GRIP_M = np.array([0.0, 0.0, 0.03])
"""Where the hand-made traces' thumb holds the handle; the axis turns about it."""


def swing(down_start_deg: float, down_end_deg: float, seconds: float, hold_s: float = 1.5) -> np.ndarray:
    """Angles from world down [deg]: a minimum-jerk swing, then held."""
    s = np.linspace(0.0, 1.0, round(seconds * RATE_HZ))
    w = s**3 * (10 - 15 * s + 6 * s * s)
    return np.concatenate([down_start_deg + (down_end_deg - down_start_deg) * w, np.full(round(hold_s * RATE_HZ), down_end_deg)])


def make_trace(down_deg: np.ndarray, thumb_along_m: float | np.ndarray = -0.07, drop_m: np.ndarray | None = None) -> TaskTrace:
    """The screwdriver turning in the world yz plane about a pinch; the thumb and index tips on its handle at the pinch.

    ``thumb_along_m``: where the pinch is along the axis from the handle-shaft junction (the handle is at negative values);
    ``drop_m``: the screwdriver (and not the fingers) falling this far at each tick."""
    n = len(down_deg)
    angle = np.deg2rad(np.asarray(down_deg))
    axis = np.stack([np.zeros(n), -np.sin(angle), -np.cos(angle)], axis=1)  # handle -> tip
    along = np.broadcast_to(np.asarray(thumb_along_m, dtype=np.float64), (n,))
    origin = GRIP_M - axis * along[:, None]
    if drop_m is not None:
        origin = origin - np.outer(drop_m, [0.0, 0.0, 1.0])
    quat = np.array([quat_z_to(a) for a in axis])
    side = np.cross(axis, [1.0, 0.0, 0.0])
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    gap = 0.013 + TIP_RADIUS_M  # tip spheres resting on the handle's flats
    tips = np.zeros((n, 6, 3))
    tips[:, 2] = GRIP_M + np.array([-gap, 0.0, 0.0])  # thumb on the -x flat
    tips[:, 3] = GRIP_M + np.array([gap, 0.0, 0.0])  # index on the +x flat
    tips[:, 4] = GRIP_M + np.array([0.08, 0.0, 0.05])  # middle and ring off it
    tips[:, 5] = GRIP_M + np.array([0.08, -0.03, 0.05])
    trace = TaskTrace(("j",), (), ("screwdriver",))
    trace.t = np.arange(n) / RATE_HZ
    trace.object_pose = {"screwdriver": np.concatenate([origin, quat], axis=1)}
    trace.fingertips_world = tips
    return trace


def test_scene_compiles_and_the_screwdriver_is_held_after_settling(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    assert sim.model.body("screwdriver").mass[0] == pytest.approx(SCREWDRIVER_MASS_KG)
    assert sim.model.body("screwdriver").ipos[2] == pytest.approx(COM_OFFSET_M)
    assert sim.data.ncon > 0 and -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 3e-3  # not sunk into the tips
    q0 = TASK.initial_q(allegro)
    before = sim.body_pose("screwdriver")
    for _ in range(60):
        sim.step(q0)
    after = sim.body_pose("screwdriver")
    # held, not falling: MuJoCo's soft friction lets it creep a few mm/s under the weight's torque about the grasp
    assert np.linalg.norm(after.position_m - before.position_m) < 0.002
    trace = TaskTrace(("j",), (), ("screwdriver",))
    trace.t = np.array([0.0])
    trace.object_pose = {"screwdriver": np.concatenate([after.position_m, after.quaternion_wxyz])[None]}
    trace.fingertips_world = sim.keypoints_world_m()[None]
    motion = pivot_motion(trace)
    assert (motion["gaps_m"][0] < 0.003).all()  # all four tips on the handle
    assert np.rad2deg(motion["down_rad"][0]) > 80.0  # still about horizontal


def test_detector_success_half_and_failures() -> None:
    success = TASK.score(make_trace(swing(88.0, 5.0, 3.0)))
    assert success.score == 1.0, success.reason
    assert success.time_s is not None and 1.5 < success.time_s < 3.1

    fast = TASK.score(make_trace(swing(88.0, 5.0, 0.15)))  # let go: it swings round in 0.15 s
    assert fast.score == 0.5 and "rad/s" in fast.reason

    down = swing(88.0, 5.0, 3.0)
    slid = TASK.score(make_trace(down, thumb_along_m=np.linspace(-0.07, -0.03, len(down))))  # the grasp slid 40 mm
    assert slid.score == 0.5 and "slid" in slid.reason

    not_down = TASK.score(make_trace(swing(88.0, 40.0, 3.0)))
    assert not_down.score == 0.0 and not_down.time_s is None

    falling = np.clip(np.linspace(-0.3, 0.5, len(down)), 0.0, None) ** 2 * 4.9 / 0.25  # it drops out of the pinch
    dropped = TASK.score(make_trace(down, drop_m=falling))
    assert dropped.score == 0.0 and "dropped" in dropped.reason

    brief = TASK.score(make_trace(swing(88.0, 5.0, 3.0, hold_s=0.1)))  # pointing down only for the last moments
    assert brief.score == 0.0


@pytest.fixture(scope="module")
def resgp_run(allegro: RobotHand):  # type: ignore[no-untyped-def]
    calibration = task_calibration(allegro)
    return run_task(get_task("pivot"), task_pipeline("resgp", allegro, calibration), method="resgp")


def test_scripted_resgp_run_scores_as_measured(resgp_run) -> None:  # type: ignore[no-untyped-def]
    assert TASK.script().fingers_used() == ("index", "middle", "ring")  # the operator uses the constraints
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE, resgp_run.score.reason
    assert TASK.score(resgp_run.trace) == resgp_run.score  # the detector is a function of the trace
    motion = pivot_motion(resgp_run.trace)
    assert np.rad2deg(motion["down_rad"][0]) > 80.0  # it started horizontal
    assert np.rad2deg(motion["down_rad"][-1]) < 25.0 and motion["held"][-1]
