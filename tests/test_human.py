"""The parametric human hand: sizes, reach, canonical keypoints, joint directions."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from respilot.errors import InvalidInputError
from respilot.frames import KEYPOINT_NAMES, canonicalize_keypoints
from respilot.glove import DIGIT_SLICES, GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.human_poses import RELAXED, pinch_pose

CHAINS = {
    "thumb": [1, 2, 3, 4],
    "index": [5, 6, 7, 8],
    "middle": [9, 10, 11, 12],
    "ring": [13, 14, 15, 16],
    "pinky": [17, 18, 19, 20],
}


def random_angles(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    size = (20,) if n is None else (n, 20)
    return rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=size)


def test_bone_lengths_follow_the_anthropometric_fractions() -> None:
    hand = HumanHand(0.19, 0.085)
    bones = hand.bone_lengths_m
    np.testing.assert_allclose(bones["middle"], [0.170 * 1.99 / 1.22 * 0.19, 0.170 * 0.19, 0.108 * 0.19])
    np.testing.assert_allclose(bones["thumb"], [0.251 * 0.19, 0.196 * 0.19, 0.158 * 0.19])
    assert hand.metacarpal_lengths_m["index"] == pytest.approx(np.hypot(0.374 * 0.19, 0.126 * 0.085))
    # Realistic sizes (radiographic means: middle proximal 44.6 mm, middle phalanx 26.3 mm, index metacarpal 68.1 mm).
    assert 0.040 < bones["middle"][0] < 0.060
    assert 0.025 < bones["middle"][1] < 0.040
    assert 0.060 < hand.metacarpal_lengths_m["index"] < 0.080


def test_bones_and_reach_scale_with_hand_size(rng: np.random.Generator) -> None:
    small, large = HumanHand(0.17, 0.08), HumanHand(0.17 * 1.15, 0.08 * 1.15)
    for digit in small.bone_lengths_m:
        np.testing.assert_allclose(large.bone_lengths_m[digit], 1.15 * small.bone_lengths_m[digit])
    angles = random_angles(rng, 50)
    np.testing.assert_allclose(large.keypoints(angles), 1.15 * small.keypoints(angles), atol=1e-12)
    # Hand length is wrist crease to middle tip: the straight hand reaches it.
    for hand in (small, large):
        straight = hand.keypoints(np.zeros(20))
        assert np.linalg.norm(straight[12] - straight[0]) == pytest.approx(hand.hand_length_m, rel=0.01)
    # Breadth stretches only sideways.
    wide = HumanHand(0.17, 0.09)
    assert wide.keypoints(np.zeros(20))[12, 2] == pytest.approx(small.keypoints(np.zeros(20))[12, 2])
    assert wide.keypoints(np.zeros(20))[5, 1] > small.keypoints(np.zeros(20))[5, 1]


def test_bone_lengths_do_not_change_with_the_pose(rng: np.random.Generator, human: HumanHand) -> None:
    keypoints = human.keypoints(random_angles(rng, 20))
    rest = human.keypoints(np.zeros(20))
    for chain in CHAINS.values():
        lengths = np.linalg.norm(np.diff(keypoints[:, chain], axis=1), axis=-1)
        rest_lengths = np.linalg.norm(np.diff(rest[chain], axis=0), axis=-1)
        np.testing.assert_allclose(lengths, np.broadcast_to(rest_lengths, lengths.shape), rtol=1e-12)


def test_keypoints_are_in_the_canonical_palm_frame(rng: np.random.Generator, human: HumanHand) -> None:
    keypoints = human.keypoints(random_angles(rng, 30))
    np.testing.assert_allclose(canonicalize_keypoints(keypoints), keypoints, atol=1e-12)
    rest = human.keypoints(np.zeros(20))
    assert rest.shape == (len(KEYPOINT_NAMES), 3)
    assert rest[5, 1] > 0 > rest[13, 1]  # index on +y (thumb side), ring on -y
    assert rest[4, 1] > rest[8, 1]  # the thumb is the most radial digit


def test_batch_equals_single(rng: np.random.Generator, human: HumanHand) -> None:
    angles = random_angles(rng, 4)
    batch = human.keypoints(angles)
    for i in range(4):
        np.testing.assert_allclose(human.keypoints(angles[i]), batch[i])


def test_joint_directions(human: HumanHand) -> None:
    rest = human.keypoints(np.zeros(20))
    flexed = np.zeros(20)
    flexed[GLOVE_CHANNELS.index("index_mcp_flex")] = np.pi / 2
    tip = human.keypoints(flexed)[8]
    assert tip[0] > 0.05  # flexion swings the finger toward +x, the palm normal
    assert tip[2] == pytest.approx(rest[5, 2], abs=1e-12)
    spread = np.zeros(20)
    spread[GLOVE_CHANNELS.index("index_mcp_spread")] = 0.3
    assert human.keypoints(spread)[8, 1] > rest[8, 1] + 0.02  # positive spread: toward the thumb


@pytest.mark.parametrize("finger, tip", [("index", 8), ("middle", 12), ("ring", 16), ("pinky", 20)])
def test_the_thumb_can_pinch_every_finger(finger: str, tip: int) -> None:
    for size in ((0.17, 0.08), (0.19, 0.085), (0.205, 0.09)):
        keypoints = HumanHand(*size).keypoints(pinch_pose(finger, *size))
        assert np.linalg.norm(keypoints[4] - keypoints[tip]) < 0.002


@pytest.mark.parametrize("finger", ["index", "middle", "ring", "pinky"])
def test_a_pinch_moves_only_the_thumb_and_the_pinching_finger(finger: str) -> None:
    pose = pinch_pose(finger)
    moved = set(np.flatnonzero(np.abs(pose - RELAXED) > 1e-9).tolist())
    thumb, digit = set(range(*DIGIT_SLICES["thumb"].indices(20))), set(range(*DIGIT_SLICES[finger].indices(20)))
    assert moved <= thumb | digit and moved & thumb and moved & digit, sorted(moved)
    assert (pose >= HUMAN_RANGE_RAD[:, 0]).all() and (pose <= HUMAN_RANGE_RAD[:, 1]).all()


def test_a_pinch_pose_cannot_be_changed_by_its_caller() -> None:
    pose = pinch_pose("ring")
    original = pose.copy()
    try:
        with contextlib.suppress(ValueError):  # a read-only pose refusing the change is a fine answer
            pose[0] += 1.0
        np.testing.assert_array_equal(pinch_pose("ring"), original)
    finally:
        pinch_pose.cache_clear()  # never leave a changed pose behind for other tests


def test_a_flexed_thumb_crosses_the_palm() -> None:
    from scipy.optimize import least_squares

    human = HumanHand(0.19, 0.085)
    angles = np.zeros(20)
    angles[2:4] = np.deg2rad(60.0)  # MCP and IP flexed: the tip moves across the palm (ulnar), not out of it
    rest, flexed = human.keypoints(np.zeros(20))[4], human.keypoints(angles)[4]
    assert rest[1] - flexed[1] > 0.06 and flexed[0] - rest[0] < 0.03
    low, high = HUMAN_RANGE_RAD[:4, 0], HUMAN_RANGE_RAD[:4, 1]
    for target_hl in ((0.15, -0.02, 0.25), (0.15, -0.1, 0.18)):  # over the palm's centre, near its base
        target = np.array(target_hl) * human.hand_length_m

        def miss(x: np.ndarray, target: np.ndarray = target) -> np.ndarray:
            pose = np.zeros(20)
            pose[:4] = x
            return human.keypoints(pose)[4] - target

        best = min(
            np.linalg.norm(least_squares(miss, start, bounds=(low, high)).fun)
            for start in (low + 0.25 * (high - low), low + 0.75 * (high - low), 0.5 * (low + high))
        )
        assert best < 0.0125, best


def test_bad_sizes_and_angles() -> None:
    with pytest.raises(InvalidInputError, match="hand_length_m = 19.0"):
        HumanHand(19.0, 0.085)
    with pytest.raises(InvalidInputError, match="not finite|non-finite"):
        HumanHand().keypoints(np.full(20, np.nan))
    with pytest.raises(InvalidInputError, match=r"\(20,\) or \(N, 20\)"):
        HumanHand().keypoints(np.zeros(19))
