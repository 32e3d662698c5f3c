"""P-to-Q in simulation: the screwdriver at rest on the palm, the detector on hand-made traces, the Res-GP runs' scores
with the pedals and with pinch intent in their place."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.calibration.model import Calibration
from respilot.hands.collision import SelfCollisionModel
from respilot.hands.robot import RobotHand
from respilot.sim.run import TaskRun, build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.p_to_q import PALM_FACE_Z_M, TASK, PToQTask, quadpod_state
from respilot.sim.tasks.screwdriver import (
    COM_OFFSET_M,
    HANDLE_INSCRIBED_RADIUS_M,
    HANDLE_LENGTH_M,
    SCREWDRIVER_MASS_KG,
    TIP_RADIUS_M,
    lowest_point_m,
    quat_z_to,
    surface_gap_m,
)

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 1.0
"""What the scripted Res-GP run scores (see docs/simulation.md)."""
MEASURED_RESGP_TIME_S = 14.52
"""When its quadpod was first held upright and off the palm to the end [s]."""
MEASURED_INTENT_TIME_S = 14.37
"""The same for ``resgp_intent`` (pinch intent in place of the pedals; it also scores 1) [s]."""


def make_trace(
    seconds: float = 2.0,
    *,
    tilt_deg: float = 0.0,
    butt_clearance_m: float = 0.01,
    off_tip: str | None = None,
    fall_from_s: float | None = None,
) -> TaskTrace:
    """A screwdriver held shaft-up above the palm centre, tilted about world y, with the four tips on its handle 20 mm
    below the junction (thumb +x, index +y, middle -x, ring -y of its axis); ``off_tip`` lifts one tip 2 cm off it,
    ``fall_from_s`` lets it drop from the tips from that time on."""
    n = round(seconds * RATE_HZ)
    t = np.arange(n) / RATE_HZ
    tilt = np.deg2rad(tilt_deg)
    axis = np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    butt = np.array([0.03, 0.0, PALM_FACE_Z_M + butt_clearance_m])
    junction = butt + HANDLE_LENGTH_M * axis
    origin = np.tile(junction, (n, 1))
    if fall_from_s is not None:
        falling = np.clip(t - fall_from_s, 0.0, None)
        origin[:, 2] -= 0.5 * 9.81 * falling**2
    quat = np.tile(quat_z_to(axis), (n, 1))
    grip = junction - 0.02 * axis
    side_x = np.array([np.cos(tilt), 0.0, -np.sin(tilt)])
    side_y = np.array([0.0, 1.0, 0.0])
    reach = HANDLE_INSCRIBED_RADIUS_M + TIP_RADIUS_M  # tip spheres on the flats
    tips = np.zeros((n, 6, 3))
    for k, direction in zip((2, 3, 4, 5), (side_x, side_y, -side_x, -side_y), strict=True):
        tips[:, k] = grip + reach * direction
    if off_tip is not None:
        k = {"thumb": 2, "index": 3, "middle": 4, "ring": 5}[off_tip]
        tips[:, k] += 0.02 * (tips[0, k] - grip) / reach
    trace = TaskTrace(("j",), (), ("screwdriver",))
    trace.t = t
    trace.object_pose = {"screwdriver": np.concatenate([origin, quat], axis=1)}
    trace.fingertips_world = tips
    return trace


def _single(pose: np.ndarray) -> TaskTrace:
    trace = TaskTrace(("j",), (), ("screwdriver",))
    trace.t = np.zeros(1)
    trace.object_pose = {"screwdriver": pose}
    trace.fingertips_world = np.zeros((1, 6, 3))
    return trace


def test_scene_compiles_and_the_screwdriver_rests_on_the_hand(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    body = sim.model.body("screwdriver")
    assert body.mass[0] == pytest.approx(SCREWDRIVER_MASS_KG)
    assert body.ipos[2] == pytest.approx(COM_OFFSET_M)
    assert -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 1e-3  # resting, not sunk into the palm
    before = sim.body_pose("screwdriver")
    pose0 = np.concatenate([before.position_m, before.quaternion_wxyz])[None]
    assert np.rad2deg(quadpod_state(_single(pose0))["tilt_rad"][0]) == pytest.approx(90.0, abs=5.0)  # lying down
    model = sim.model
    touching = {model.body(model.geom_bodyid[g]).name for c in sim.data.contact[: sim.data.ncon] for g in (c.geom1, c.geom2)}
    middle = {model.body(model.jnt_bodyid[model.joint(j).id]).name for j in allegro.joint_names[allegro.fingers["middle"]]}
    assert touching - {"screwdriver"} <= middle and len(touching) > 2  # on the middle finger's knuckle and first links
    butt_x = before.position_m[0] + HANDLE_LENGTH_M  # the axis points along the fingers (-x)
    assert abs(butt_x) < 0.003 and abs(before.position_m[1]) < 1e-3  # the butt at the palm's finger edge, on the middle finger
    assert -0.004 < lowest_point_m(pose0)[0, 2] - PALM_FACE_Z_M < 0.001
    q0 = TASK.initial_q(allegro)
    for _ in range(60):
        sim.step(q0)
    after = sim.body_pose("screwdriver")
    assert np.linalg.norm(after.position_m - before.position_m) < 1e-4
    assert np.abs(after.quaternion_wxyz - before.quaternion_wxyz).max() < 1e-3


def test_geometry_helpers_measure_the_hull() -> None:
    pose0 = np.concatenate([[0.0, 0.0, 0.5], quat_z_to(np.array([1.0, 0.0, 0.0]))])[None]  # lying along +x
    # 4 mm over the handle's top flat, 2 mm over the shaft
    above = [[-0.05, 0.0, 0.5 + HANDLE_INSCRIBED_RADIUS_M + 0.004], [0.05, 0.0, 0.5 + 0.003 + 0.002]]
    points = np.array([above])
    assert surface_gap_m(pose0, points)[0] == pytest.approx([0.004, 0.002], abs=1e-9)
    assert lowest_point_m(pose0)[0, 2] == pytest.approx(0.5 - HANDLE_INSCRIBED_RADIUS_M)  # a flat faces down
    # the handle's ends are flat: 10 mm past the butt on the axis is 10 mm away, and the chamfer is measured as it is
    beyond = np.array([[[-HANDLE_LENGTH_M - 0.01, 0.0, 0.5], [-HANDLE_LENGTH_M + 0.006, 0.0, 0.5 + HANDLE_INSCRIBED_RADIUS_M]]])
    assert surface_gap_m(pose0, beyond)[0] == pytest.approx([0.01, 0.0], abs=1e-9)


def test_detector_success_half_and_failures() -> None:
    success = TASK.score(make_trace())
    assert success.score == 1.0, success.reason
    assert success.time_s is not None and success.time_s < 0.1

    on_palm = TASK.score(make_trace(butt_clearance_m=0.0005))
    assert on_palm.score == 0.5 and "palm" in on_palm.reason

    tilted = TASK.score(make_trace(tilt_deg=45.0, butt_clearance_m=0.02))
    assert tilted.score == 0.5 and "tilted" in tilted.reason
    assert np.rad2deg(quadpod_state(make_trace(tilt_deg=45.0))["tilt_rad"][0]) == pytest.approx(45.0)

    three = TASK.score(make_trace(off_tip="index"))
    assert three.score == 0.0 and "index" not in three.reason.split(":")[-1]

    dropped = TASK.score(make_trace(3.0, fall_from_s=1.5))
    assert dropped.score == 0.0 and "dropped" in dropped.reason

    brief = TASK.score(make_trace(0.5))  # held only for 0.5 s
    assert brief.score == 0.0


@pytest.fixture(scope="module")
def calibration(allegro: RobotHand) -> Calibration:
    return task_calibration(allegro)


@pytest.fixture(scope="module")
def resgp_run(allegro: RobotHand, calibration: Calibration) -> TaskRun:
    return run_task(get_task("p_to_q"), task_pipeline("resgp", allegro, calibration), method="resgp")


@pytest.fixture(scope="module")
def intent_run(allegro: RobotHand, calibration: Calibration) -> TaskRun:
    return run_task(get_task("p_to_q"), task_pipeline("resgp_intent", allegro, calibration), method="resgp_intent")


def test_scripted_resgp_run_scores_as_measured(resgp_run: TaskRun) -> None:
    assert TASK.script().fingers_used() == ("index", "middle", "ring")  # the operator uses the constraints
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE, resgp_run.score.reason
    assert resgp_run.score.time_s == pytest.approx(MEASURED_RESGP_TIME_S, abs=0.01)
    assert TASK.score(resgp_run.trace) == resgp_run.score  # the detector is a function of the trace
    state = quadpod_state(resgp_run.trace)
    assert np.rad2deg(state["tilt_rad"][0]) > 80.0  # it started lying down
    assert np.rad2deg(state["tilt_rad"][-1]) < 30.0  # and ends upright
    assert state["quadpod"][-1] and not state["palm_supports"][-1]
    assert state["clearance_m"][-1] > 0.01  # lifted well clear of the palm, not just past the 2 mm tolerance


def test_pinch_intent_holds_the_quadpod_without_crossing_fingers(
    allegro: RobotHand, resgp_run: TaskRun, intent_run: TaskRun
) -> None:
    """With pinch intent in place of the pedals the quadpod scores 1 too (docs/simulation.md): the ring engages from
    the operator's pinch, the middle and index press by the operator's own fingers, and q_c never puts a link of one
    finger into another's, where the pedal run's three constraints drive the index into the middle and the middle
    into the ring (the handle keeps them apart in the physics)."""
    assert intent_run.trace.error == ""
    held = {f for f, on in zip(intent_run.trace.fingers, intent_run.trace.constrained[-1], strict=True) if on}
    assert held == {"ring"}  # the thumb-ring pinch, engaged from the operator's hand; middle and index by position
    assert intent_run.score.score == 1.0, intent_run.score.reason
    assert intent_run.score.time_s == pytest.approx(MEASURED_INTENT_TIME_S, abs=0.01)
    state = quadpod_state(intent_run.trace)
    assert state["quadpod"][-1] and not state["palm_supports"][-1] and state["clearance_m"][-1] > 0.01
    model = SelfCollisionModel(allegro)
    trace = intent_run.trace
    for k in range(0, len(trace.t), 30):  # every 0.1 s of the run
        pinching = [f for f, on in zip(trace.fingers, trace.constrained[k], strict=True) if on]
        assert model.contacts(trace.q_c[k], pinching=pinching) == [], f"t = {trace.t[k]:.2f} s"

    pedal = resgp_run.trace
    constrained = [f for f, on in zip(pedal.fingers, pedal.constrained[-1], strict=True) if on]
    assert set(constrained) == {"index", "middle", "ring"}
    depths: dict[frozenset[str], float] = {}
    for contact in model.contacts(pedal.q_c[-1], pinching=constrained):
        pair = frozenset(contact.groups)
        depths[pair] = max(depths.get(pair, 0.0), contact.depth_m)
    assert depths[frozenset({"index", "middle"})] > 0.005  # measured 8.9 mm
    assert depths[frozenset({"middle", "ring"})] > 0.005  # measured 7.5 mm
    assert model.contacts(pedal.q_sim[-1], pinching=constrained) == []  # in the physics the links do not meet


@pytest.mark.parametrize("offset_m", [(0.003, 0.0), (0.0, -0.003)])
def test_the_result_does_not_hang_on_the_exact_start(
    allegro: RobotHand, calibration: Calibration, offset_m: tuple[float, float]
) -> None:
    run = run_task(PToQTask(offset_m), task_pipeline("resgp", allegro, calibration), method="resgp")
    assert run.score.score == MEASURED_RESGP_SCORE, run.score.reason
