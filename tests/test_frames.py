"""HandFrame validation and the canonical palm frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from respilot.errors import HumanRangeError, InvalidInputError, RespilotError
from respilot.frames import HandFrame, canonicalize_keypoints, keypoint_index, palm_frame_rotation
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand

from .conftest import random_rotation


def pose(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])


def test_keypoints_in_any_frame_are_canonicalised(rng: np.random.Generator, human: HumanHand) -> None:
    canonical = human.keypoints(pose(rng))
    for _ in range(5):
        rotation, offset = random_rotation(rng), rng.normal(size=3)
        seen_by_camera = canonical @ rotation.T + offset
        frame = HandFrame.from_keypoints(seen_by_camera, 1.5)
        np.testing.assert_allclose(frame.keypoints_palm_m, canonical, atol=1e-12)
        assert frame.timestamp_s == 1.5
        np.testing.assert_allclose(palm_frame_rotation(seen_by_camera), rotation, atol=1e-12)


def test_a_left_hand_is_mirrored_into_the_right_hand_frame(rng: np.random.Generator, human: HumanHand) -> None:
    canonical = human.keypoints(pose(rng))
    left_hand = canonical * [1, -1, 1]  # mirror image of the same pose
    rotation = random_rotation(rng)
    frame = HandFrame.from_keypoints(left_hand @ rotation.T, side="left")
    np.testing.assert_allclose(frame.keypoints_palm_m, canonical, atol=1e-12)


def test_batches_canonicalise_per_frame(rng: np.random.Generator, human: HumanHand) -> None:
    canonical = human.keypoints(np.stack([pose(rng) for _ in range(3)]))
    moved = np.stack([c @ random_rotation(rng).T + rng.normal(size=3) for c in canonical])
    np.testing.assert_allclose(canonicalize_keypoints(moved), canonical, atol=1e-12)


def test_frames_are_read_only_copies(human: HumanHand) -> None:
    angles = np.zeros(20)
    frame = HandFrame(0.0, angles, human.keypoints(angles))
    angles[0] = 1.0
    assert frame.glove_angles_rad is not None and frame.glove_angles_rad[0] == 0.0
    with pytest.raises(ValueError):
        frame.glove_angles_rad[0] = 2.0


@pytest.mark.parametrize(
    ("angles", "error", "message"),
    [
        (np.zeros(19), InvalidInputError, r"shape \(20,\), got \(19,\)"),
        (np.r_[np.zeros(5), np.nan, np.zeros(14)], InvalidInputError, "index_mcp_flex is nan"),
        (np.r_[np.zeros(19), np.inf], InvalidInputError, "pinky_dip_flex is inf"),
        (np.r_[np.zeros(6), 90.0, np.zeros(13)], HumanRangeError, r"index_pip_flex = 90 rad .* \(are the angles in degrees\?\)"),
        (np.r_[np.zeros(8), -1.5, np.zeros(11)], HumanRangeError, "middle_mcp_spread"),
    ],
)
def test_bad_glove_angles(angles: np.ndarray, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        HandFrame(0.0, angles)
    assert issubclass(error, RespilotError)


def test_angles_a_little_outside_the_textbook_range_are_accepted() -> None:
    for angles in (HUMAN_RANGE_RAD[:, 1] + 0.3, HUMAN_RANGE_RAD[:, 0] - 0.3):
        frame = HandFrame(0.0, angles)
        assert frame.glove_angles_rad is not None
        np.testing.assert_array_equal(frame.glove_angles_rad, angles)  # accepted unchanged, not clipped


def test_bad_keypoints(rng: np.random.Generator, human: HumanHand) -> None:
    canonical = human.keypoints(pose(rng))
    with pytest.raises(InvalidInputError, match="not in the canonical palm frame.*from_keypoints"):
        HandFrame(0.0, keypoints_palm_m=canonical + 0.1)
    broken = canonical.copy()
    broken[8, 1] = np.nan
    with pytest.raises(InvalidInputError, match="keypoint index_tip is not finite"):
        HandFrame.from_keypoints(broken)
    with pytest.raises(InvalidInputError, match=r"shape \(\.\.\., 21, 3\)"):
        HandFrame.from_keypoints(canonical[:20])
    collapsed = canonical.copy()
    collapsed[9] = collapsed[0]
    with pytest.raises(InvalidInputError, match="degenerate"):
        HandFrame.from_keypoints(collapsed)
    with pytest.raises(InvalidInputError, match="needs glove_angles_rad, keypoints_palm_m or both"):
        HandFrame(0.0)
    with pytest.raises(InvalidInputError, match="timestamp_s is nan"):
        HandFrame(float("nan"), np.zeros(20))


def test_keypoint_names() -> None:
    assert keypoint_index("wrist") == 0
    assert keypoint_index("index_tip") == 8
    assert keypoint_index("pinky_tip") == 20
    with pytest.raises(RespilotError, match="unknown human keypoint 'toe'"):
        keypoint_index("toe")
    assert len(GLOVE_CHANNELS) == 20 and GLOVE_CHANNELS[0] == "thumb_cmc_spread"


def test_a_method_that_needs_angles_says_so(human: HumanHand) -> None:
    from respilot.errors import MissingInputError
    from respilot.retarget.base import require_glove_angles

    frame = HandFrame(2.0, keypoints_palm_m=human.keypoints(np.zeros(20)))
    with pytest.raises(MissingInputError, match="'joint' needs glove angles, but the frame at t=2 s carries only keypoints"):
        require_glove_angles(frame, "joint")
    np.testing.assert_array_equal(require_glove_angles(HandFrame(0.0, np.zeros(20)), "joint"), np.zeros(20))


def test_keypoints_in_the_wrong_unit_are_named(human: HumanHand, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    keypoints = human.keypoints(np.zeros(20))
    HandFrame.from_keypoints(keypoints * (0.13 / 0.19))  # a 13 cm child's hand is still a hand
    for scale, hint in ((1000.0, "millimetres"), (100.0, "centimetres"), (0.1, "2-30 cm")):
        with pytest.raises(InvalidInputError, match=hint):
            HandFrame.from_keypoints(keypoints * scale)
    batch = np.stack([keypoints, keypoints * 1000.0])
    with pytest.raises(InvalidInputError, match=r"at index \(1,\)"):
        canonicalize_keypoints(batch)

    from respilot.cli import main

    session = tmp_path / "mm.npz"
    np.savez(session, keypoints=np.repeat(keypoints[None] * 1000.0, 3, axis=0))
    assert main(["retarget", str(session), "--out", str(tmp_path / "q.npz"), "--no-progress"]) == 2
    error = capsys.readouterr().err
    assert "frame 0" in error and "millimetres" in error, error
    assert not (tmp_path / "q.npz").exists()
