"""Card in simulation: the scene at rest, the detector on hand-made traces, the scripted Res-GP run's score."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.hands.robot import RobotHand
from respilot.sim.run import build_task_simulation, run_task, task_calibration, task_pipeline
from respilot.sim.sink import TaskTrace
from respilot.sim.tasks import get_task
from respilot.sim.tasks.card import (
    CARD_HALF_M,
    CARD_MASS_KG,
    CARD_POSITION_M,
    TABLE_EDGE_X_M,
    TASK,
    TIP_RADIUS_M,
    card_points_world_m,
    pinched,
    table_distance_m,
)

RATE_HZ = 300.0
MEASURED_RESGP_SCORE = 1.0
MEASURED_RESGP_TIME_S = 12.87
"""What the scripted Res-GP run scores and when (lifted off, pinched between the thumb's tip and the middle's
distal segment: see docs/simulation.md)."""

REST = np.array(CARD_POSITION_M)
LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
OVERHANG = np.array([TABLE_EDGE_X_M - 0.02, REST[1], REST[2]])
"""A card centre with the card 62 mm over the edge (its near end is pinched there)."""
TOUCH_M = CARD_HALF_M[2] + TIP_RADIUS_M


def make_trace(
    centres_m: np.ndarray, thumb_m: np.ndarray | None, finger_m: np.ndarray | None, index_m: np.ndarray | None = None
) -> TaskTrace:
    """A level card at ``centres_m`` (T, 3), the thumb, middle and index tips at the given points (T, 3) (else far away)."""
    n = len(centres_m)
    tips = np.full((n, 6, 3), 1.0)
    if thumb_m is not None:
        tips[:, 2] = thumb_m
    if finger_m is not None:
        tips[:, 4] = finger_m
    if index_m is not None:
        tips[:, 3] = index_m
    trace = TaskTrace(tuple(f"j{i}" for i in range(16)), ("index", "middle", "ring"), ("card",))
    trace.t = np.arange(n) / RATE_HZ
    trace.object_pose = {"card": np.concatenate([centres_m, np.tile(LEVEL, (n, 1))], axis=1)}
    trace.q_sim = np.zeros((n, 16))
    trace.fingertips_world = tips
    return trace


def path(start: np.ndarray, end: np.ndarray, seconds: float, hold_s: float = 1.0) -> np.ndarray:
    n = round(seconds * RATE_HZ)
    return np.concatenate([np.linspace(start, end, n), np.tile(end, (round(hold_s * RATE_HZ), 1))])


def test_scene_compiles_and_the_card_lies_still_on_the_table(allegro: RobotHand) -> None:
    sim = build_task_simulation(TASK, allegro)
    assert sim.model.body("card").mass[0] == pytest.approx(CARD_MASS_KG)
    assert 2 * sim.model.geom("card_box").size[2] == pytest.approx(0.00076)  # the real thickness
    before = sim.body_pose("card")
    assert before.position_m[2] == pytest.approx(REST[2], abs=3e-4)  # on the table, not sunk into it
    assert -float(np.min(sim.data.contact.dist[: sim.data.ncon])) < 5e-4
    q0 = TASK.initial_q(allegro)
    for _ in range(60):
        sim.step(q0)
    after = sim.body_pose("card")
    assert np.linalg.norm(after.position_m - before.position_m) < 1e-4
    assert np.abs(after.quaternion_wxyz - before.quaternion_wxyz).max() < 1e-3


def test_geometry_helpers() -> None:
    on_table = card_points_world_m(np.concatenate([REST, LEVEL]))
    assert table_distance_m(on_table).min() < 1e-6
    lifted = card_points_world_m(np.concatenate([OVERHANG + [0.0, 0.0, 0.03], LEVEL]))
    assert table_distance_m(lifted).min() > 0.02


def test_detector_success_half_and_failures() -> None:
    up = np.array([0.0, 0.0, 0.03])
    pinch_point = OVERHANG - [CARD_HALF_M[0] - 0.015, 0.0, 0.0]  # 15 mm in from the card's near end
    slid = path(REST, OVERHANG, 2.0, 0.5)
    lift = path(OVERHANG, OVERHANG + up, 1.0)
    centres = np.concatenate([slid, lift])
    offset = centres - OVERHANG
    below = pinch_point + offset - [0.0, 0.0, TOUCH_M]
    above = pinch_point + offset + [0.0, 0.0, TOUCH_M]
    success = TASK.score(make_trace(centres, below, above))
    assert success.score == 1.0
    assert success.time_s is not None and 2.5 < success.time_s < 2.8  # pinched all along; clear 5 mm into the lift
    assert pinched(make_trace(centres, below, above)).all()

    flat = np.concatenate([slid, np.tile(OVERHANG, (300, 1))])
    flat_below = pinch_point + (flat - OVERHANG) - [0.0, 0.0, TOUCH_M]
    flat_above = pinch_point + (flat - OVERHANG) + [0.0, 0.0, TOUCH_M]
    touching = TASK.score(make_trace(flat, flat_below, flat_above))  # pinched where the card lies on the edge
    assert touching.score == 0.5 and "touching the table" in touching.reason

    one_sided = TASK.score(make_trace(centres, below, None))  # resting on the thumb alone
    assert one_sided.score == 0.5 and "not held by a two-sided pinch" in one_sided.reason

    left = TASK.score(make_trace(np.tile(REST, (600, 1)), None, REST + [0.0, 0.0, TOUCH_M]))
    assert left.score == 0.0 and left.time_s is None and "not picked up" in left.reason
    fell = TASK.score(make_trace(path(OVERHANG, OVERHANG - [0.05, 0.0, 0.5], 1.0), None, None))  # off the edge, down
    assert fell.score == 0.0 and fell.reason == "dropped: it fell off the table (500 mm below its top at the end)"

    same_side = TASK.score(make_trace(flat, flat_above, flat_above + [0.02, 0.0, 0.0]))  # both tips on top: no pinch
    assert same_side.score == 0.0

    pressed = TASK.score(make_trace(centres, below + [0.0, 0.0, 0.005], above))  # thumb squeezed 5 mm into the face
    assert pressed.score == 1.0
    scissors = TASK.score(make_trace(centres, None, below, index_m=above))  # two fingers, no thumb: a pinch too
    assert scissors.score == 1.0
    off_card = TASK.score(make_trace(centres, below + [0.0, CARD_HALF_M[1] + 0.02, 0.0], above))  # thumb beside the card
    assert off_card.score == 0.5 and "not held by a two-sided pinch" in off_card.reason


@pytest.fixture(scope="module")
def resgp_runs(allegro: RobotHand):  # type: ignore[no-untyped-def]
    calibration = task_calibration(allegro)
    return [run_task(get_task("card"), task_pipeline("resgp", allegro, calibration), method="resgp") for _ in range(2)]


def test_scripted_resgp_run_scores_as_measured(resgp_runs) -> None:  # type: ignore[no-untyped-def]
    resgp_run, again = resgp_runs
    assert TASK.script().fingers_used() == ("middle",)  # the operator uses a constraint
    assert resgp_run.trace.error == ""
    assert resgp_run.trace.constrained.any()
    assert resgp_run.score.score == MEASURED_RESGP_SCORE
    # 12.87 s with single-threaded BLAS (respilot's default), 12.78 s with numpy's threads: both in this tolerance
    assert resgp_run.score.time_s == pytest.approx(MEASURED_RESGP_TIME_S, abs=0.15)
    assert again.score == resgp_run.score  # deterministic: the same script gives the same run
    np.testing.assert_array_equal(again.trace.object_pose["card"], resgp_run.trace.object_pose["card"])
    assert TASK.score(resgp_run.trace) == resgp_run.score  # the detector is a function of the trace
    centre = resgp_run.trace.object_pose["card"][:, :3]
    assert centre[-1, 0] < TABLE_EDGE_X_M < centre[0, 0]  # slid from the table to over the edge
