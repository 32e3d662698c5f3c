"""The inverse human hand model: keypoints (any frame, any hand size) -> the 20 glove angles."""

from __future__ import annotations

import time

import numpy as np
import pytest

from respilot.errors import InvalidInputError
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.human_inverse import glove_angles_from_keypoints

from .conftest import random_rotation

HAND_SIZES = [(0.17, 0.08), (0.19, 0.085), (0.205, 0.09)]
# The first flexion of every digit (thumb CMC flexion, finger MCP flexion): the gimbal joints.
FIRST_FLEX = [4 * digit + 1 for digit in range(5)]
GROUPS = {
    "spread (thumb CMC, finger MCP)": [0, 4, 8, 12, 16],
    "first flexion (thumb CMC, finger MCP)": [1, 5, 9, 13, 17],
    "second flexion (thumb MCP, finger PIP)": [2, 6, 10, 14, 18],
    "third flexion (thumb IP, finger DIP)": [3, 7, 11, 15, 19],
}


def random_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """Angles within the human range, the gimbal flexions kept at least 10 deg from +-90 deg."""
    low, high = HUMAN_RANGE_RAD[:, 0].copy(), HUMAN_RANGE_RAD[:, 1].copy()
    limit = np.deg2rad(80.0)
    low[FIRST_FLEX] = np.maximum(low[FIRST_FLEX], -limit)
    high[FIRST_FLEX] = np.minimum(high[FIRST_FLEX], limit)
    return rng.uniform(low, high, size=(n, 20))


def test_first_flex_channels_are_the_gimbal_joints() -> None:
    assert [GLOVE_CHANNELS[i] for i in FIRST_FLEX] == [
        "thumb_cmc_flex",
        "index_mcp_flex",
        "middle_mcp_flex",
        "ring_mcp_flex",
        "pinky_mcp_flex",
    ]
    assert sorted(i for group in GROUPS.values() for i in group) == list(range(20))


@pytest.mark.parametrize(("length_m", "breadth_m"), HAND_SIZES)
def test_round_trip_through_the_forward_model(rng: np.random.Generator, length_m: float, breadth_m: float) -> None:
    hand = HumanHand(length_m, breadth_m)
    angles = random_angles(rng, 500)
    recovered = glove_angles_from_keypoints(hand.keypoints(angles))
    assert recovered.shape == (500, 20)
    np.testing.assert_allclose(recovered, angles, rtol=0, atol=1e-6)
    # A single frame gives a (20,) vector equal to its row of the batch.
    single = glove_angles_from_keypoints(hand.keypoints(angles[7]))
    assert single.shape == (20,)
    np.testing.assert_allclose(single, recovered[7], rtol=0, atol=1e-12)
    # Edge of the range: the all-zero hand and the range limits (MCP flexion capped at 80 deg).
    edges = np.stack([np.zeros(20), HUMAN_RANGE_RAD[:, 0], np.minimum(HUMAN_RANGE_RAD[:, 1], np.deg2rad(80.0))])
    np.testing.assert_allclose(glove_angles_from_keypoints(hand.keypoints(edges)), edges, rtol=0, atol=1e-6)


def test_any_frame_gives_the_same_angles(rng: np.random.Generator) -> None:
    hand = HumanHand(0.19, 0.085)
    angles = random_angles(rng, 50)
    canonical = hand.keypoints(angles)
    # A different rotation and translation for every frame of the batch.
    rotations = np.stack([random_rotation(rng) for _ in range(50)])
    offsets = rng.normal(scale=0.5, size=(50, 1, 3))
    moved = np.einsum("nij,nkj->nki", rotations, canonical) + offsets
    assert np.abs(moved - canonical).max() > 0.05
    np.testing.assert_allclose(glove_angles_from_keypoints(moved), angles, rtol=0, atol=1e-6)


def test_a_mirrored_left_hand_gives_the_right_hands_angles(rng: np.random.Generator) -> None:
    hand = HumanHand(0.17, 0.08)
    angles = random_angles(rng, 50)
    left = hand.keypoints(angles) * np.array([1.0, -1.0, 1.0])
    rotation, offset = random_rotation(rng), rng.normal(size=3)
    left_anywhere = left @ rotation.T + offset
    np.testing.assert_allclose(glove_angles_from_keypoints(left, side="left"), angles, rtol=0, atol=1e-6)
    np.testing.assert_allclose(glove_angles_from_keypoints(left_anywhere, side="left"), angles, rtol=0, atol=1e-6)
    # Read as a right hand, the mirrored keypoints are not the same pose.
    assert np.abs(glove_angles_from_keypoints(left, side="right") - angles).max() > 0.5


def test_tracker_noise_stays_near_the_geometric_floor(rng: np.random.Generator) -> None:
    hand = HumanHand(0.19, 0.085)
    angles = random_angles(rng, 200)
    noisy = hand.keypoints(angles) + rng.normal(scale=0.002, size=(200, 21, 3))  # 2 mm per coordinate
    rotation = random_rotation(rng)
    error = np.abs(glove_angles_from_keypoints(noisy @ rotation.T + 0.3, side="right") - angles)
    per_channel = np.median(error, axis=0)
    report = ", ".join(f"{name} {value:.3f}" for name, value in zip(GLOVE_CHANNELS, per_channel, strict=True))
    # Bounds on the median absolute error per group [rad]. What any per-frame geometric estimate can do:
    # a joint angle between bones of lengths L1, L2 with sigma = 2 mm noise on their three endpoints has,
    # to first order, std sigma * sqrt(1/L1^2 + (1/L1 + 1/L2)^2 + 1/L2^2), median |error| 0.674 std.
    # For a 0.19 m hand that is about 0.15 rad at the index DIP (L 27 mm / 18 mm), 0.17 at the pinky
    # DIP, 0.10 at the thumb IP, 0.08-0.12 at the PIPs and thumb MCP, and 0.04-0.07 for the first
    # segment's flex and spread (long proximal phalanges, plus the noise of the palm frame itself). Measured medians,
    # pooled per group, over 20 seeds: spread 0.059-0.069, first flexion 0.048-0.056, second 0.081-0.092,
    # third 0.120-0.139 rad (this seed: 0.064, 0.051, 0.091, 0.135), i.e. at that floor. The bounds sit
    # 15-30 % above the worst seed: not flaky, and an estimator noticeably noisier than first-order
    # propagation fails them. (Dropping the planar projection or fixing the flexion axis at e_y barely
    # changes these medians under isotropic noise; the round-trip tests catch such mistakes.)
    bounds = {
        "spread (thumb CMC, finger MCP)": 0.08,
        "first flexion (thumb CMC, finger MCP)": 0.07,
        "second flexion (thumb MCP, finger PIP)": 0.11,
        "third flexion (thumb IP, finger DIP)": 0.17,
    }
    medians = {group: float(np.median(error[:, channels])) for group, channels in GROUPS.items()}
    summary = "; ".join(f"{group}: {medians[group]:.3f} (bound {bounds[group]})" for group in GROUPS)
    print(f"\nmedian |error| with 2 mm noise [rad]: {summary}\nper channel: {report}")
    for group, bound in bounds.items():
        assert medians[group] < bound, f"{group}: median |error| {medians[group]:.3f} rad >= {bound}; {summary}; {report}"
    # And no single channel far worse (worst channel over 20 seeds: 0.18 rad, a pinky or index DIP).
    assert per_channel.max() < 0.22, report


def test_bad_input_is_rejected() -> None:
    good = HumanHand().keypoints(np.zeros(20))
    for shape in [(21,), (21, 2), (20, 3), (2, 2, 21, 3), (3, 21)]:
        with pytest.raises(InvalidInputError, match="shape"):
            glove_angles_from_keypoints(np.zeros(shape))
    nan = good.copy()
    nan[8, 1] = np.nan
    with pytest.raises(InvalidInputError, match="index_tip is not finite"):
        glove_angles_from_keypoints(nan)
    batch = np.stack([good, good])
    batch[1, 0, 2] = np.inf
    with pytest.raises(InvalidInputError, match="wrist is not finite"):
        glove_angles_from_keypoints(batch)
    collapsed = good.copy()
    collapsed[11] = collapsed[10]
    with pytest.raises(InvalidInputError, match="middle_pip and middle_dip coincide"):
        glove_angles_from_keypoints(collapsed)
    with pytest.raises(InvalidInputError, match="degenerate"):
        glove_angles_from_keypoints(np.zeros((21, 3)))
    with pytest.raises(InvalidInputError, match="side"):
        glove_angles_from_keypoints(good, side="both")
    assert glove_angles_from_keypoints(np.zeros((0, 21, 3))).shape == (0, 20)


def test_speed_of_a_large_batch(rng: np.random.Generator) -> None:
    keypoints = HumanHand().keypoints(random_angles(rng, 10_000))
    glove_angles_from_keypoints(keypoints[:10])  # warm up
    start = time.perf_counter()
    angles = glove_angles_from_keypoints(keypoints)
    elapsed = time.perf_counter() - start
    print(f"\nglove_angles_from_keypoints: 10,000 frames in {elapsed * 1e3:.1f} ms ({elapsed / 1e4 * 1e6:.2f} us/frame)")
    assert angles.shape == (10_000, 20)


def test_a_noisy_fist_keeps_its_spread_and_flexion() -> None:
    from respilot.bench.trajectory import FIST

    hand = HumanHand()
    rng = np.random.default_rng(7)
    clean = hand.keypoints(FIST)
    np.testing.assert_allclose(glove_angles_from_keypoints(clean), FIST, atol=1e-9)  # MCP flexed 85 deg
    noisy = clean[None] + rng.normal(scale=0.002, size=(300, 21, 3))
    error = np.abs(glove_angles_from_keypoints(noisy) - FIST)
    spreads = [4, 8, 12, 16]
    # A finger curled past the gimbal point is read from its bend plane: no flips to the mirrored branch.
    assert error[:, spreads].max() < 0.6, error[:, spreads].max()
    assert np.median(error, axis=0).max() < 0.2


def test_a_table_top_is_read_with_a_human_spread() -> None:
    # Straight fingers at 90 deg MCP flexion, the DIPs slightly hyperextended: the spread barely moves a
    # keypoint, and the exact twin (s + pi, pi - f, -joints) must not be returned (it was, for 5 of 1,300
    # sweep frames, as a spread of -178 deg that HandFrame then rejected).
    hand = HumanHand(0.18, 0.08)
    rng = np.random.default_rng(8)
    angles = np.zeros((200, 20))
    for start in (4, 8, 12, 16):
        angles[:, start] = np.deg2rad(rng.uniform(-5.0, 5.0, 200))
        angles[:, start + 1] = np.deg2rad(rng.uniform(86.0, 90.0, 200))
        angles[:, start + 2] = np.deg2rad(rng.uniform(0.0, 1.0, 200))
        angles[:, start + 3] = np.deg2rad(rng.uniform(-3.0, 0.0, 200))
    recovered = glove_angles_from_keypoints(hand.keypoints(angles))
    spreads = recovered[:, [4, 8, 12, 16]]
    assert np.abs(spreads).max() < np.deg2rad(10.0)
    np.testing.assert_allclose(hand.keypoints(recovered), hand.keypoints(angles), atol=1e-9)
