"""The inverse human hand model: keypoints (any frame, any hand size) -> the 20 glove angles."""

from __future__ import annotations

import numpy as np
import pytest

from respilot.errors import InvalidInputError
from respilot.frames import N_KEYPOINTS, HandFrame, canonicalize_keypoints
from respilot.glove import DIGIT_SLICES, DIGITS, GLOVE_CHANNELS, HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.hands.human import _THUMB_PRONATION_RAD, HumanHand, _thumb_base_rotation
from respilot.hands.human_inverse import glove_angles_from_keypoints
from respilot.hands.human_poses import FIST
from respilot.retarget.base import glove_angles_of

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


def test_a_noisy_fist_keeps_its_spread_and_flexion() -> None:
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


def fist_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """The benchmark's fist and curled hands around it, fingers flexed past the gimbal point at the MCP."""
    angles = FIST + np.deg2rad(rng.uniform(-10.0, 10.0, size=(n, 20)))
    angles[0] = FIST
    return angles


def table_top_angles(rng: np.random.Generator, n: int) -> np.ndarray:
    """Straight fingers at 86-90 deg MCP flexion, the DIPs slightly hyperextended (where the axis evidence of
    the first segment and of the bend nearly cancel); the first rows exactly at 90 deg and straight (no
    evidence at all: y' falls back to e_y) and with a slight spread or bend."""
    angles = np.zeros((n, 20))
    for start in (4, 8, 12, 16):
        angles[:, start] = np.deg2rad(rng.uniform(-5.0, 5.0, n))
        angles[:, start + 1] = np.deg2rad(rng.uniform(86.0, 90.0, n))
        angles[:, start + 2] = np.deg2rad(rng.uniform(0.0, 1.0, n))
        angles[:, start + 3] = np.deg2rad(rng.uniform(-3.0, 0.0, n))
    angles[:4, 4:] = 0.0
    angles[:4, 5::4] = np.pi / 2
    angles[1, 4::4], angles[2, 6::4], angles[3, 7::4] = 0.05, 0.01, -0.02
    return angles


POSES = {"random": random_angles, "fist": fist_angles, "table top": table_top_angles}


@pytest.mark.parametrize("noise_m", [0.0, 0.002])
@pytest.mark.parametrize("poses", list(POSES))
def test_the_fast_path_matches_the_reference_implementation(rng: np.random.Generator, poses: str, noise_m: float) -> None:
    hand = HumanHand(0.19, 0.085)
    keypoints = hand.keypoints(POSES[poses](rng, 2000)) + rng.normal(scale=noise_m, size=(2000, 21, 3))
    rotation, offset = random_rotation(rng), rng.normal(size=3)
    moved = keypoints @ rotation.T + offset
    left = (keypoints * np.array([1.0, -1.0, 1.0])) @ rotation.T + offset
    expected = _reference_glove_angles(moved)
    # canonical=True: the reference canonicalises `moved` to exactly these keypoints first.
    canonical = canonicalize_keypoints(moved)
    np.testing.assert_allclose(glove_angles_from_keypoints(canonical, canonical=True), expected, rtol=0, atol=1e-12)
    single = np.stack([glove_angles_from_keypoints(frame, canonical=True) for frame in canonical])
    np.testing.assert_allclose(single, expected, rtol=0, atol=1e-12)
    # What the retargeters call on a keypoint-only frame.
    frames = [HandFrame.from_keypoints(points) for points in moved[:100]]
    np.testing.assert_allclose(np.stack([glove_angles_of(frame) for frame in frames]), expected[:100], rtol=0, atol=1e-12)
    # The default path, in any frame and for a mirrored left hand, batched and frame by frame.
    np.testing.assert_allclose(glove_angles_from_keypoints(moved), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(glove_angles_from_keypoints(moved[7]), expected[7], rtol=0, atol=1e-12)
    expected_left = _reference_glove_angles(left, side="left")
    np.testing.assert_allclose(glove_angles_from_keypoints(left, side="left"), expected_left, rtol=0, atol=1e-12)
    np.testing.assert_allclose(glove_angles_from_keypoints(left[7], side="left"), expected_left[7], rtol=0, atol=1e-12)


def test_the_fast_path_checks_its_input() -> None:
    good = HumanHand().keypoints(np.zeros(20))
    with pytest.raises(InvalidInputError, match="shape"):
        glove_angles_from_keypoints(np.zeros((20, 3)), canonical=True)
    for index, name in [(8, "index_tip"), (0, "wrist")]:
        bad = good.copy()
        bad[index, 1] = np.inf
        with pytest.raises(InvalidInputError, match=f"{name} is not finite"):
            glove_angles_from_keypoints(bad, canonical=True)
    batch = np.stack([good, good, good])
    batch[2, 3] = batch[2, 2]
    with pytest.raises(InvalidInputError, match="thumb_mcp and thumb_ip coincide in frame 2"):
        glove_angles_from_keypoints(batch, canonical=True)
    with pytest.raises(InvalidInputError, match="side"):
        glove_angles_from_keypoints(good, side="both", canonical=True)
    assert glove_angles_from_keypoints(np.zeros((0, 21, 3)), canonical=True).shape == (0, 20)


# The implementation before the single-frame fast path (a Python loop over the digits, each doing its own
# small numpy calls), copied verbatim except for the input checks, which only raise. The fast path must
# reproduce it, not merely round-trip the forward model.
def _reference_glove_angles(keypoints_m: np.ndarray, *, side: str = "right") -> np.ndarray:
    points = np.asarray(keypoints_m, dtype=np.float64)
    canonical = canonicalize_keypoints(points, side=side).reshape(-1, N_KEYPOINTS, 3)
    out = np.empty((canonical.shape[0], N_GLOVE_ANGLES))
    thumb_base = _thumb_base_rotation()
    for i, digit in enumerate(DIGITS):
        first = 1 + 4 * i
        segments = np.diff(canonical[:, first : first + 4], axis=1)  # (N, 3 segments, 3)
        if i == 0:
            segments = _reference_unpronate(segments @ thumb_base)  # row vectors: (B.T d).T = d.T B
        out[:, DIGIT_SLICES[digit]] = _reference_chain_angles(segments)
    return out.reshape(*points.shape[:-2], N_GLOVE_ANGLES)


def _reference_unpronate(segments: np.ndarray) -> np.ndarray:
    axis = segments[:, 0] / np.linalg.norm(segments[:, 0], axis=-1, keepdims=True)
    c, s = np.cos(-_THUMB_PRONATION_RAD), np.sin(-_THUMB_PRONATION_RAD)
    out = segments.copy()
    for k in (1, 2):
        v = segments[:, k]
        along = np.einsum("nc,nc->n", axis, v)[:, None] * axis
        out[:, k] = v * c + np.cross(axis, v) * s + along * (1.0 - c)
    return out


def _reference_chain_angles(segments: np.ndarray) -> np.ndarray:
    directions = segments / np.linalg.norm(segments, axis=-1, keepdims=True)
    d0 = directions[:, 0]
    from_first = np.stack([np.zeros(len(d0)), d0[:, 2], -d0[:, 1]], axis=-1)  # +-|cos f| y'
    bend = np.cross(directions[:, :-1], directions[:, 1:]).sum(axis=1)  # ~ (sin t1 + sin t2) y'
    bend[:, 0] = 0.0  # y' is perpendicular to the palm normal in the model
    first_strength = np.linalg.norm(from_first, axis=-1)
    bend_strength = np.linalg.norm(bend, axis=-1)
    flip = (np.einsum("nc,nc->n", from_first, bend) < 0.0) & (bend_strength > first_strength)
    from_first[flip] *= -1.0
    axis = from_first * first_strength[:, None] + bend * bend_strength[:, None]
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-300), np.array([0.0, 1.0, 0.0]))
    spread = np.arctan2(-axis[:, 2], axis[:, 1])
    spread_direction = np.stack([np.zeros_like(spread), np.sin(spread), np.cos(spread)], axis=-1)  # Rx(-s) e_z
    flex = np.arctan2(d0[:, 0], np.einsum("nc,nc->n", d0, spread_direction))
    planar = directions - np.einsum("nkc,nc->nk", directions, axis)[..., None] * axis[:, None, :]
    u, v = planar[:, :-1], planar[:, 1:]
    sine = np.einsum("nkc,nc->nk", np.cross(u, v), axis)
    cosine = np.einsum("nkc,nkc->nk", u, v)
    joints = np.arctan2(sine, cosine)
    twin = np.abs(spread) > 0.5 * np.pi
    spread = np.where(twin, spread - np.copysign(np.pi, spread), spread)
    flex = np.where(twin, np.pi - flex, flex)
    flex = np.where(flex > np.pi, flex - 2.0 * np.pi, flex)
    joints = np.where(twin[:, None], -joints, joints)
    return np.column_stack([spread, flex, joints])
