"""Invariants, checked by hypothesis on generated inputs: any finite frame gives a finite command inside the
limits (every method, and the pipeline with constraints); constraints are met whenever they are feasible;
V / atan2 round trip; the calibration file round trip is bit-identical."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.calibration.file import load_calibration, save_calibration
from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.config import load_config
from respilot.constraints import ConstraintConfig, ConstraintProjector
from respilot.factory import build_pipeline, build_retargeter, with_epochs
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.gp.representation import angles_from_rows, rows_from_angles
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.pipeline import Controller, ControllerConfig
from respilot.retarget.base import Retargeter

METHODS = ("joint", "ik", "hkvm", "dexpilot", "nn", "gp", "resnn", "resgp")
SLOW = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def calibration(allegro: RobotHand) -> Calibration:
    library = load_pose_library(hand=allegro)
    return calibrate(SyntheticOperator(seed=3).calibrate(library), allegro, library, operator={"name": "p"})


@pytest.fixture(scope="module")
def retargeters(allegro: RobotHand, calibration: Calibration) -> dict[str, Retargeter]:
    out = {}
    for method in METHODS:
        settings_: object = with_epochs(load_config(method), 200) if method in ("nn", "resnn") else method
        out[method] = build_retargeter(settings_, allegro, calibration=calibration)  # type: ignore[arg-type]
    return out


def _inside(hand: RobotHand, q: np.ndarray) -> bool:
    return bool(np.isfinite(q).all() and (q >= hand.lower_rad).all() and (q <= hand.upper_rad).all())


frames_strategy = st.builds(
    lambda fractions, size, noise, kind: (np.array(fractions), size, noise, kind),
    st.lists(st.floats(-0.15, 1.15, allow_nan=False), min_size=20, max_size=20),  # up to 15 % beyond the human range
    st.floats(0.15, 0.23),  # hand length [m]
    st.floats(0.0, 0.004),  # keypoint noise [m]
    st.sampled_from(["both", "glove", "keypoints"]),
)


def _frame(case: tuple[np.ndarray, float, float, str], seed: int) -> HandFrame:
    fractions, size, noise, kind = case
    angles = HUMAN_RANGE_RAD[:, 0] + fractions * (HUMAN_RANGE_RAD[:, 1] - HUMAN_RANGE_RAD[:, 0])
    keypoints = HumanHand(size, 0.45 * size).keypoints(angles) + np.random.default_rng(seed).normal(scale=noise, size=(21, 3))
    if kind == "glove":
        return HandFrame(0.0, glove_angles_rad=angles)
    frame = HandFrame.from_keypoints(keypoints)
    return frame if kind == "keypoints" else HandFrame(0.0, angles, frame.keypoints_palm_m)


@SLOW
@given(case=frames_strategy, seed=st.integers(0, 2**16))
def test_any_finite_frame_gives_a_finite_configuration_within_limits(
    allegro: RobotHand, retargeters: dict[str, Retargeter], case: tuple[np.ndarray, float, float, str], seed: int
) -> None:
    frame = _frame(case, seed)
    for method, retargeter in retargeters.items():
        result = retargeter.retarget(frame)
        assert _inside(allegro, result.q), method


@SLOW
@given(case=frames_strategy, seed=st.integers(0, 2**16), constrained=st.sets(st.sampled_from(["index", "middle", "ring"])))
def test_the_pipeline_always_commands_a_finite_configuration_within_limits(
    allegro: RobotHand,
    retargeters: dict[str, Retargeter],
    case: tuple[np.ndarray, float, float, str],
    seed: int,
    constrained: set[str],
) -> None:
    pipeline = build_pipeline(retargeters["resgp"], constrained=sorted(constrained))
    controller = Controller(allegro, ControllerConfig(filter_alpha=0.5))
    result = pipeline.compute_desired_q(_frame(case, seed))
    assert _inside(allegro, result.q_c) and result.constrained == frozenset(constrained)
    controller.update(result, received_s=0.0)
    for k in range(3):
        assert _inside(allegro, controller.tick(k / 300.0).q)


@settings(max_examples=40, deadline=None)
@given(
    fractions=st.lists(st.floats(0.05, 0.95), min_size=16, max_size=16),
    kick=st.lists(st.floats(-0.3, 0.3), min_size=16, max_size=16),
    finger=st.sampled_from(["index", "middle", "ring"]),
)
def test_a_feasible_constraint_is_met(fractions: list[float], kick: list[float], finger: str) -> None:
    hand = RobotHand.load("allegro_right")
    q_true = hand.lower_rad + np.array(fractions) * (hand.upper_rad - hand.lower_rad)
    tips = hand.keypoint_positions(q_true)
    distance = float(np.linalg.norm(tips[hand.fingertips[finger]] - tips[hand.fingertips["thumb"]]))
    projector = ConstraintProjector(hand, ConstraintConfig(distance_m=distance))  # q_true meets it: feasible
    result = projector.project(hand.clip(q_true + np.array(kick)), [finger])
    # met, whether SLSQP converged or its evaluation limit stopped it on the constraint (it zigzags now and then)
    assert result.status in (Status.CONVERGED, Status.MAX_EVALS), result.message
    assert result.residual_m <= projector.config.tolerance_m
    assert _inside(hand, result.q)
    if result.status is Status.CONVERGED:  # and no further from q_d than the feasible configuration we know of
        assert result.cost <= float(np.sum((q_true - hand.clip(q_true + np.array(kick))) ** 2)) + 1e-9


@given(angles=st.lists(st.floats(-np.pi, np.pi, exclude_min=True), min_size=1, max_size=8))
def test_the_angle_representation_round_trips(angles: list[float]) -> None:
    q = np.array(angles)
    rows = rows_from_angles(q)
    np.testing.assert_allclose(np.linalg.norm(rows, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(angles_from_rows(rows), q, atol=1e-12)
    np.testing.assert_allclose(angles_from_rows(3.7 * rows), q, atol=1e-12)  # a() reads the direction only


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 1000), length=st.floats(0.165, 0.2), paper=st.booleans())
def test_the_calibration_file_round_trip_is_bit_identical(allegro: RobotHand, seed: int, length: float, paper: bool) -> None:
    library = load_pose_library(hand=allegro)
    operator = SyntheticOperator(seed=seed, hand_length_m=length, hand_breadth_m=0.45 * length)
    settings_ = load_config("resgp_paper" if paper else "resgp")
    if paper:  # the paper's fitter is Adam for 3000 epochs; a few keep the property test quick
        import msgspec

        settings_ = msgspec.structs.replace(settings_, gp=msgspec.structs.replace(settings_.gp, adam_epochs=50))
    calibration = calibrate(operator.calibrate(library), allegro, library, operator={"name": "r"}, settings=settings_)
    with tempfile.TemporaryDirectory() as folder:
        first, second = Path(folder) / "a.json", Path(folder) / "b.json"
        save_calibration(calibration, first)
        restored = load_calibration(first, hand=allegro)
        save_calibration(restored, second)
        assert first.read_bytes() == second.read_bytes()
        assert restored.settings == calibration.settings
        np.testing.assert_array_equal(restored.base_q_rad, calibration.base_q_rad)
