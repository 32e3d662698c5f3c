"""The joint-space baseline: linear range mapping, reversal, clipping, degenerate ranges."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.joint import JointRetargeter


def channel(name: str) -> int:
    return GLOVE_CHANNELS.index(name)


def test_the_recorded_range_maps_onto_the_robot_range(allegro: RobotHand) -> None:
    rng = np.random.default_rng(3)
    recording = rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=(400, 20))
    retargeter = JointRetargeter.from_recording(allegro, recording)
    low, high = recording.min(axis=0), recording.max(axis=0)
    at_low = retargeter.retarget(HandFrame(0.0, low)).q
    at_high = retargeter.retarget(HandFrame(0.0, high)).q
    fingers = np.r_[0:12, 13:16]  # index, middle, ring, and the thumb's joints 13-15
    np.testing.assert_allclose(at_low[fingers], allegro.lower_rad[fingers])
    np.testing.assert_allclose(at_high[fingers], allegro.upper_rad[fingers])
    # the thumb's first pair runs the other way: CMC spread out to the side = joint 12 at its lower limit
    assert at_low[12] == pytest.approx(allegro.upper_rad[12]) and at_high[12] == pytest.approx(allegro.lower_rad[12])
    middle = retargeter.retarget(HandFrame(0.0, (low + high) / 2)).q
    np.testing.assert_allclose(middle[fingers], ((allegro.lower_rad + allegro.upper_rad) / 2)[fingers], atol=1e-12)
    # index MCP flexion drives joint 1, linearly
    angles = (low + high) / 2
    angles[channel("index_mcp_flex")] = low[channel("index_mcp_flex")] + 0.25 * (high - low)[channel("index_mcp_flex")]
    q = retargeter.retarget(HandFrame(0.0, angles)).q
    assert q[1] == pytest.approx(allegro.lower_rad[1] + 0.25 * (allegro.upper_rad[1] - allegro.lower_rad[1]))


def test_beyond_the_range_is_clipped_and_a_flat_range_maps_to_the_middle(allegro: RobotHand) -> None:
    recording = np.zeros((10, 20))
    recording[:, channel("index_pip_flex")] = np.linspace(0.0, 1.0, 10)
    retargeter = JointRetargeter.from_recording(allegro, recording)
    angles = np.zeros(20)
    angles[channel("index_pip_flex")] = 1.5  # beyond what was recorded
    q = retargeter.retarget(HandFrame(0.0, angles)).q
    assert q[2] == pytest.approx(allegro.upper_rad[2])
    assert q[6] == pytest.approx((allegro.lower_rad[6] + allegro.upper_rad[6]) / 2)  # middle PIP never moved
    allegro.check_configuration(q)


def test_keypoint_frames_work_through_the_inverse_model(allegro: RobotHand) -> None:
    rng = np.random.default_rng(1)
    recording = rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=(50, 20))
    retargeter = JointRetargeter.from_recording(allegro, recording)
    angles = recording[7]
    by_keypoints = retargeter.retarget(HandFrame(0.0, keypoints_palm_m=HumanHand().keypoints(angles))).q
    np.testing.assert_allclose(by_keypoints, retargeter.retarget(HandFrame(0.0, angles)).q, atol=1e-9)


def test_bad_input(allegro: RobotHand, tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError, match=r"shape \(T, 20\)"):
        JointRetargeter.from_recording(allegro, np.zeros((0, 20)))
    with pytest.raises(InvalidInputError, match="non-finite"):
        JointRetargeter.from_recording(allegro, np.full((3, 20), np.nan))
    bad = {"method": "joint", "fingers": {"index": {"digit": "index", "channels": ["mcp_spread", "mcp_flex"]}}}
    with pytest.raises(ConfigError, match="pairs 2 channels with the 4 joints of index"):
        JointRetargeter(allegro, HUMAN_RANGE_RAD, bad)
    wrong = {
        "method": "joint",
        "fingers": {"index": {"digit": "index", "channels": ["ip_flex", "mcp_flex", "pip_flex", "dip_flex"]}},
    }
    with pytest.raises(ConfigError, match="unknown glove channel index_ip_flex"):
        JointRetargeter(allegro, HUMAN_RANGE_RAD, wrong)
