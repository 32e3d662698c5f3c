"""Glove angles derived from noisy keypoints (a camera) are low-passed before Res-GP's residual reads them, and
``evaluate fidelity --keypoint-noise-mm`` measures the methods on the synthetic operators as a camera reports them."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.errors import ConfigError, InvalidInputError
from respilot.evaluation.fidelity import evaluate_fidelity, operator_sequence, with_tracking_noise
from respilot.evaluation.operators import paper_operators
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human_inverse import glove_angles_from_keypoints
from respilot.hands.human_poses import FIST, OPEN, min_jerk_path
from respilot.hands.robot import RobotHand
from respilot.retarget.derived_angles import DERIVED_ANGLE_CUTOFF_HZ, DerivedAngleFilter
from respilot.retarget.residual import ResidualRetargeter

RATE_HZ = 100.0
NOISE_M = 0.002


@pytest.fixture(scope="module")
def operator() -> SyntheticOperator:
    return SyntheticOperator()


@pytest.fixture(scope="module")
def calibration(allegro: RobotHand, operator: SyntheticOperator) -> Calibration:
    library = load_pose_library(hand=allegro)
    return calibrate(operator.calibrate(library), allegro, library, operator={"name": "default"}, direct_gp=False)


def _camera_frames(keypoints_m: np.ndarray, seed: int = 0) -> list[HandFrame]:
    """Keypoint-only frames at 100 Hz with NOISE_M of Gaussian noise on every coordinate."""
    noisy = keypoints_m + np.random.default_rng(seed).normal(0.0, NOISE_M, keypoints_m.shape)
    return [HandFrame.from_keypoints(points, k / RATE_HZ) for k, points in enumerate(noisy)]


def test_a_gloves_angles_pass_and_derived_ones_are_low_passed(operator: SyntheticOperator) -> None:
    still = operator.personal(OPEN)
    clean = glove_angles_from_keypoints(operator.hand.keypoints(still), canonical=True)
    frames = _camera_frames(np.repeat(operator.hand.keypoints(still)[None], 600, axis=0))
    smoother = DerivedAngleFilter()
    glove = HandFrame(0.0, still, operator.hand.keypoints(still))
    assert np.array_equal(smoother.angles(glove), still)  # a glove's angles as they are
    raw = np.stack([glove_angles_from_keypoints(f.keypoints_palm_m, canonical=True) for f in frames])
    filtered = np.stack([smoother.angles(f) for f in frames])
    settled = slice(100, None)  # after five time constants
    raw_rms = np.sqrt(np.mean((raw[settled] - clean) ** 2))
    filtered_rms = np.sqrt(np.mean((filtered[settled] - clean) ** 2))
    assert math.radians(4.0) < raw_rms < math.radians(15.0)  # the inverse amplifies 2 mm into degrees
    assert filtered_rms < 0.3 * raw_rms  # a first-order 1 Hz low-pass keeps about 18 % of white noise at 100 Hz
    step_raw = np.sqrt(np.mean(np.diff(raw[settled], axis=0) ** 2))
    step_filtered = np.sqrt(np.mean(np.diff(filtered[settled], axis=0) ** 2))
    assert step_filtered < 0.1 * step_raw


def test_the_low_pass_follows_a_step_with_its_time_constant(operator: SyntheticOperator) -> None:
    a, b = (operator.hand.keypoints(operator.personal(pose)) for pose in (OPEN, FIST))
    derived_a, derived_b = (glove_angles_from_keypoints(points, canonical=True) for points in (a, b))
    smoother = DerivedAngleFilter()
    smoother.angles(HandFrame.from_keypoints(a, 0.0))
    n = 16  # 0.16 s, about one time constant
    out = [smoother.angles(HandFrame.from_keypoints(b, k / RATE_HZ)) for k in range(1, n + 1)]
    expected = 1.0 - math.exp(-2.0 * math.pi * DERIVED_ANGLE_CUTOFF_HZ * n / RATE_HZ)
    moved = np.abs(derived_b - derived_a) > 0.1
    assert moved.sum() >= 5
    covered = (out[-1] - derived_a)[moved] / (derived_b - derived_a)[moved]
    assert covered == pytest.approx(np.full(moved.sum(), expected), abs=1e-9)
    # the same instant again keeps the value; a gap or a step back in time starts again at the frame's angles
    assert np.array_equal(smoother.angles(HandFrame.from_keypoints(b, n / RATE_HZ)), out[-1])
    assert np.allclose(smoother.angles(HandFrame.from_keypoints(a, n / RATE_HZ + 0.6)), derived_a)
    smoother.angles(HandFrame.from_keypoints(b, 5.0))
    assert np.allclose(smoother.angles(HandFrame.from_keypoints(a, 1.0)), derived_a)
    smoother.reset()
    assert np.allclose(smoother.angles(HandFrame.from_keypoints(b, 2.0)), derived_b)
    assert np.allclose(DerivedAngleFilter(None).angles(HandFrame.from_keypoints(b, 0.0)), derived_b)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="derived-angle cutoff"):
            DerivedAngleFilter(bad)


def test_res_gp_on_noisy_camera_keypoints_does_not_jump(
    allegro: RobotHand, operator: SyntheticOperator, calibration: Calibration
) -> None:
    """A slow close of the hand (2 s) seen by a camera with 2 mm noise: with the low-pass the residual's output moves
    smoothly; reading the raw derived angles, it jumps by tenths of a radian from frame to frame."""
    path = np.stack(list(min_jerk_path(operator.personal(OPEN), operator.personal(FIST), 200)))
    frames = _camera_frames(operator.hand.keypoints(path))
    largest = {}
    for cutoff in (DERIVED_ANGLE_CUTOFF_HZ, None):
        retargeter = build_retargeter("resgp", allegro, calibration=calibration)
        assert isinstance(retargeter, ResidualRetargeter)
        retargeter.derived_angles = DerivedAngleFilter(cutoff)
        q = np.stack([retargeter.retarget(frame).q for frame in frames])
        largest[cutoff] = float(np.abs(np.diff(q, axis=0)).max())
    assert largest[DERIVED_ANGLE_CUTOFF_HZ] < 0.25 < largest[None]


def test_a_sweep_with_tracking_noise_is_scored_on_the_clean_hand(allegro: RobotHand) -> None:
    sequence = operator_sequence(paper_operators()[0], allegro, passes=1, calibrate=False)
    sequence.frames = sequence.frames[:600]
    noisy = with_tracking_noise(sequence, NOISE_M, seed=3)
    clean = np.stack([f.keypoints_palm_m for f in sequence.frames])
    assert np.array_equal(noisy.truth_keypoints_m, clean) and noisy.keypoint_noise_m == NOISE_M
    assert all(f.glove_angles_rad is None for f in noisy.frames)  # what a camera reports: keypoints only
    moved = np.stack([f.keypoints_palm_m for f in noisy.frames]) - clean
    assert 0.5 * NOISE_M < np.sqrt(np.mean(moved**2)) < 2.0 * NOISE_M
    both = evaluate_fidelity([sequence, noisy], allegro, methods=("hkvm",), keep_traces=0)
    plain, camera = (entry["results"]["hkvm"] for entry in both["sequences"])
    assert camera["pinch_frames"] == plain["pinch_frames"] > 0  # the metrics read the clean hand
    assert camera["jerk_rms"] > 2.0 * plain["jerk_rms"]  # the method read the noisy one
    assert [entry["keypoint_noise_mm"] for entry in both["sequences"]] == [0.0, pytest.approx(2.0)]
    for bad in (-0.001, float("nan")):
        with pytest.raises(InvalidInputError, match="tracking noise"):
            with_tracking_noise(sequence, bad)


def test_the_cli_takes_the_tracking_noise(tmp_path: Path, fidelity_cli: Callable[[list[str]], int]) -> None:
    out = tmp_path / "noisy"
    argv = ["--operators", "1", "--passes", "1", "--methods", "hkvm", "--keypoint-noise-mm", "2", "--out", str(out)]
    assert fidelity_cli(argv) == 0
    payload = json.loads((out / "fidelity.json").read_text())
    assert payload["sequences"][0]["keypoint_noise_mm"] == pytest.approx(2.0)
    assert "with 2 mm of tracking noise" in (out / "fidelity.md").read_text()
    for bad in ("-1", "60", "nan"):
        with pytest.raises(ConfigError, match="--keypoint-noise-mm"):
            fidelity_cli(["--operators", "1", "--keypoint-noise-mm", bad, "--out", str(out)])
