"""The joint-space baseline: linear range mapping, reversal, clipping, degenerate ranges."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from respilot.config import JointConfig, JointFingerMap, config_to_dict, convert_config, load_config
from respilot.errors import ConfigError, InvalidInputError, MissingInputError, UnknownNameError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget import Status
from respilot.retarget.joint import JointRetargeter, joint_pairs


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


def test_the_preset_pairs_every_robot_joint_with_its_glove_channel(allegro: RobotHand) -> None:
    config = load_config("joint")
    assert isinstance(config, JointConfig) and convert_config(config_to_dict(config)) == config
    assert config.fingers["thumb"] == JointFingerMap(
        digit="thumb", channels=("cmc_spread", "cmc_flex", "mcp_flex", "ip_flex"), reversed=(True, False, False, False)
    )
    robot, glove, reversed_ = joint_pairs(allegro, config)
    np.testing.assert_array_equal(robot, np.arange(16))
    finger_channels = ("mcp_spread", "mcp_flex", "pip_flex", "dip_flex")
    expected = [f"{digit}_{c}" for digit in ("index", "middle", "ring") for c in finger_channels]
    expected += ["thumb_cmc_spread", "thumb_cmc_flex", "thumb_mcp_flex", "thumb_ip_flex"]
    assert [GLOVE_CHANNELS[g] for g in glove] == expected
    assert np.flatnonzero(reversed_).tolist() == [12]
    # the default mapping of the retargeter is the preset
    assert JointRetargeter(allegro, HUMAN_RANGE_RAD).config == config


def test_a_mapping_of_some_fingers_keeps_the_others_at_rest(allegro: RobotHand) -> None:
    config = JointConfig(
        fingers={"middle": JointFingerMap(digit="ring", channels=("mcp_spread", "mcp_flex", "pip_flex", "dip_flex"))}
    )
    retargeter = JointRetargeter(allegro, HUMAN_RANGE_RAD, config)
    angles = HUMAN_RANGE_RAD[:, 1].copy()  # every channel at its upper end
    result = retargeter.retarget(HandFrame(0.0, angles))
    np.testing.assert_allclose(result.q[4:8], allegro.upper_rad[4:8])  # the middle follows the operator's ring
    rest = allegro.clip(np.zeros(16))
    np.testing.assert_array_equal(result.q[np.r_[0:4, 8:16]], rest[np.r_[0:4, 8:16]])
    assert result.status is Status.CONVERGED and result.n_evals == 0 and np.isnan(result.cost)


def test_the_factory_maps_a_recorded_range(allegro: RobotHand) -> None:
    rng = np.random.default_rng(5)
    recording = rng.uniform(HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1], size=(100, 20))
    built = build_retargeter("joint", allegro, recorded_angles_rad=recording)
    direct = JointRetargeter.from_recording(allegro, recording)
    assert isinstance(built, JointRetargeter) and built.config == load_config("joint")
    for angles in recording[:5]:
        np.testing.assert_array_equal(built.retarget(HandFrame(0.0, angles)).q, direct.retarget(HandFrame(0.0, angles)).q)
    with pytest.raises(MissingInputError, match="method 'joint' needs an operator calibration"):
        build_retargeter("joint", allegro)


def test_bad_input(allegro: RobotHand) -> None:
    with pytest.raises(InvalidInputError, match=r"shape \(T, 20\)"):
        JointRetargeter.from_recording(allegro, np.zeros((0, 20)))
    with pytest.raises(InvalidInputError, match="non-finite"):
        JointRetargeter.from_recording(allegro, np.full((3, 20), np.nan))
    with pytest.raises(InvalidInputError, match=r"finite \(20, 2\) array, got \(20, 3\)"):
        JointRetargeter(allegro, np.zeros((20, 3)))
    bad = convert_config({"method": "joint", "fingers": {"index": {"digit": "index", "channels": ["mcp_spread", "mcp_flex"]}}})
    with pytest.raises(ConfigError, match="pairs 2 channels with the 4 joints of index"):
        JointRetargeter(allegro, HUMAN_RANGE_RAD, bad)
    wrong = convert_config(
        {"method": "joint", "fingers": {"index": {"digit": "index", "channels": ["ip_flex", "mcp_flex", "pip_flex", "dip_flex"]}}}
    )
    with pytest.raises(ConfigError, match="unknown glove channel index_ip_flex"):
        JointRetargeter(allegro, HUMAN_RANGE_RAD, wrong)
    with pytest.raises(UnknownNameError, match="unknown finger 'pinky'; known: index, middle, ring, thumb"):
        JointRetargeter(allegro, HUMAN_RANGE_RAD, msgspec.structs.replace(wrong, fingers={"pinky": wrong.fingers["index"]}))
    for raw, message in [
        ({"method": "joint"}, "the joint mapping needs at least one finger"),
        ({"method": "joint", "fingers": {"index": {"digit": "index"}}}, "missing required field `channels`"),
        (
            {"method": "joint", "fingers": {"index": {"digit": "index", "channels": ["mcp_flex"], "reversed": [True, False]}}},
            "reversed has 2 entries for 1 channels",
        ),
        (
            {"method": "joint", "fingers": {"index": {"digit": "index", "channels": ["mcp_flex"], "flip": [True]}}},
            "unknown field `flip`",
        ),
    ]:
        with pytest.raises(ConfigError, match=message):
            convert_config(raw)
