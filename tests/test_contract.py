"""The retargeter contract, held by every method: finite and within limits, warm start, reset, bad input,
keypoint-only and glove-only frames. One suite, parametrised over the eight methods of the paper and the
residual on another base; a new method joins by being added to METHODS."""

from __future__ import annotations

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.config import ResGPConfig, load_config
from respilot.errors import RespilotError
from respilot.factory import build_retargeter, with_epochs
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, Status, WarmStartedRetargeter
from respilot.retarget.derived_angles import DerivedAngleFilter
from respilot.retarget.residual import ResidualRetargeter

METHODS = ("joint", "ik", "hkvm", "dexpilot", "nn", "gp", "resnn", "resgp", "resgp_dexpilot")
FAST_EPOCHS = 200  # the contract is not about how well the networks fit


@pytest.fixture(scope="module")
def calibrations(allegro: RobotHand) -> dict[str, Calibration]:
    library = load_pose_library(hand=allegro)
    samples = SyntheticOperator(seed=7).calibrate(library)
    out = {}
    for preset in ("resgp", "resgp_dexpilot"):
        out[preset] = calibrate(
            samples, allegro, library, operator={"name": "c"}, settings=load_config(preset, expect=ResGPConfig)
        )
    return out


def build(method: str, hand: RobotHand, calibrations: dict[str, Calibration]) -> Retargeter:
    if method == "resgp_dexpilot":
        return build_retargeter("resgp", hand, calibration=calibrations["resgp_dexpilot"])
    settings: object = method
    if method in ("nn", "resnn"):
        settings = with_epochs(load_config(method), FAST_EPOCHS)
    return build_retargeter(settings, hand, calibration=calibrations["resgp"])  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def frames() -> list[HandFrame]:
    t, angles = benchmark_trajectory(150, seed=11)
    keypoints = HumanHand().keypoints(angles)  # the 0.19 m model: the hand every method's presets use for glove-only frames
    return [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]


@pytest.fixture(scope="module", params=METHODS)
def method(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def _inside(hand: RobotHand, q: np.ndarray) -> bool:
    return bool(
        q.shape == (hand.n_joints,) and np.isfinite(q).all() and (q >= hand.lower_rad).all() and (q <= hand.upper_rad).all()
    )


def test_the_name_is_the_method(allegro: RobotHand, calibrations: dict[str, Calibration], method: str) -> None:
    retargeter = build(method, allegro, calibrations)
    assert retargeter.name == ("resgp" if method == "resgp_dexpilot" else method)
    assert retargeter.hand is allegro


def test_every_output_is_finite_and_within_limits(
    allegro: RobotHand, calibrations: dict[str, Calibration], method: str, frames: list[HandFrame]
) -> None:
    retargeter = build(method, allegro, calibrations)
    statuses = set()
    for frame in frames:
        result = retargeter.retarget(frame)
        assert _inside(allegro, result.q), (method, frame.timestamp_s)
        assert result.time_ms > 0.0 and 0.0 <= result.residual_ms <= result.time_ms
        statuses.add(result.status)
    assert statuses <= {Status.CONVERGED, Status.ROUNDOFF}  # an everyday trajectory: every solve converges


def test_warm_start_and_reset(
    allegro: RobotHand, calibrations: dict[str, Calibration], method: str, frames: list[HandFrame]
) -> None:
    retargeter = build(method, allegro, calibrations)
    first = [retargeter.retarget(frame) for frame in frames[:40]]
    again = retargeter.retarget(frames[39])  # the same frame once more, from its own solution: (almost) no move
    np.testing.assert_allclose(again.q, first[-1].q, atol=0.02)  # IK's proximal term lets a held pose settle a little
    if np.isfinite(again.cost):
        assert again.cost <= first[-1].cost * (1 + 1e-9) + 1e-12  # and never for the worse
    if isinstance(retargeter, WarmStartedRetargeter):
        np.testing.assert_array_equal(retargeter.previous_q, again.q)  # the warm start is the last output
    retargeter.reset()
    fresh = build(method, allegro, calibrations)
    for frame in frames[:5]:  # after reset the run repeats a fresh retargeter's, bit for bit
        np.testing.assert_array_equal(retargeter.retarget(frame).q, fresh.retarget(frame).q)


def test_keypoint_only_and_glove_only_frames(
    allegro: RobotHand, calibrations: dict[str, Calibration], method: str, frames: list[HandFrame]
) -> None:
    both, glove, points = (build(method, allegro, calibrations) for _ in range(3))
    if isinstance(points, ResidualRetargeter):  # derived angles unfiltered: the camera low-pass is checked below
        points.derived_angles = DerivedAngleFilter(None)
    for frame in frames[::10]:
        q_both = both.retarget(frame).q
        q_glove = glove.retarget(HandFrame(frame.timestamp_s, glove_angles_rad=frame.glove_angles_rad)).q
        q_points = points.retarget(HandFrame(frame.timestamp_s, keypoints_palm_m=frame.keypoints_palm_m)).q
        for q in (q_glove, q_points):
            assert _inside(allegro, q)
            # the keypoints are the human model's for these angles, and the inverse model is exact: the same input
            np.testing.assert_allclose(q, q_both, atol=1e-6)
    if isinstance(points, ResidualRetargeter):  # with the low-pass a held pose is reached within a second or two
        camera, gloved = build(method, allegro, calibrations), build(method, allegro, calibrations)
        q_camera, q_gloved = [], []
        for k, frame in enumerate([frames[0]] + [frames[-1]] * 150):  # a jump to another pose, then held 1.5 s
            q_camera.append(camera.retarget(HandFrame(0.01 * k, keypoints_palm_m=frame.keypoints_palm_m)).q)
            q_gloved.append(gloved.retarget(HandFrame(0.01 * k, frame.glove_angles_rad, frame.keypoints_palm_m)).q)
        assert np.abs(q_camera[1] - q_gloved[1]).max() > 0.01  # one frame after the jump the low-pass still lags
        np.testing.assert_allclose(q_camera[-1], q_gloved[-1], atol=2e-3)


def test_bad_input_is_refused_with_a_clear_error_or_held(
    allegro: RobotHand, calibrations: dict[str, Calibration], method: str, frames: list[HandFrame]
) -> None:
    retargeter = build(method, allegro, calibrations)
    good = retargeter.retarget(frames[0]).q
    broken = frames[1].keypoints_palm_m.copy()  # type: ignore[union-attr]
    broken[7] = broken[6]  # the index DIP on its PIP: no bone direction, no glove angles
    frame = HandFrame(frames[1].timestamp_s, keypoints_palm_m=broken)
    if retargeter.needs_glove_angles:
        with pytest.raises(RespilotError, match="index_pip and index_dip coincide"):
            retargeter.retarget(frame)
    else:  # the vector and tip methods read only the keypoints: a legal input for them
        assert _inside(allegro, retargeter.retarget(frame).q)
    assert _inside(allegro, good)
