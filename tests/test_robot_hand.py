"""RobotHand: kinematics of the built-in Allegro against hand computation, finite differences,
Pinocchio and MuJoCo; hand descriptions and their errors."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from respilot.errors import HandDescriptionError, ModelError, RespilotError, UnknownNameError
from respilot.hands.robot import RobotHand, builtin_hands

DATA = Path(__file__).parents[1] / "src" / "respilot" / "hands" / "data"
FINGER_LENGTH_M = 0.0164 + 0.054 + 0.0384 + 0.0267
FIVE_DEG = np.deg2rad(5.0)


def tip(hand: RobotHand, q: np.ndarray, finger: str) -> np.ndarray:
    return hand.keypoint_positions(q)[hand.fingertips[finger]]


def test_builtin_hand_names_and_layout(allegro: RobotHand) -> None:
    assert "allegro_right" in builtin_hands()
    assert allegro.joint_names == tuple(f"joint_{i}.0" for i in range(16))
    assert allegro.fingers == {"index": slice(0, 4), "middle": slice(4, 8), "ring": slice(8, 12), "thumb": slice(12, 16)}
    assert allegro.keypoint_names == ("wrist", "palm", "thumb_tip", "index_tip", "middle_tip", "ring_tip")
    assert allegro.human_keypoint("index_tip") == "index_tip"


def test_limits_match_the_vendor_table(allegro: RobotHand) -> None:
    finger = [(-0.47, 0.47), (-0.196, 1.61), (-0.174, 1.709), (-0.227, 1.618)]
    thumb = [(0.263, 1.396), (-0.105, 1.163), (-0.189, 1.644), (-0.162, 1.719)]
    expected = np.array(finger * 3 + thumb)
    np.testing.assert_allclose(np.c_[allegro.lower_rad, allegro.upper_rad], expected)


def test_tips_at_zero_configuration(allegro: RobotHand) -> None:
    q = np.zeros(16)
    np.testing.assert_allclose(tip(allegro, q, "middle"), [0, 0, 0.0007 + FINGER_LENGTH_M], atol=1e-9)
    direction = np.array([0.0, np.sin(FIVE_DEG), np.cos(FIVE_DEG)])
    np.testing.assert_allclose(tip(allegro, q, "index"), [0, 0.0435, -0.001542] + FINGER_LENGTH_M * direction, atol=1e-6)
    mirrored = direction * [1, -1, 1]
    np.testing.assert_allclose(tip(allegro, q, "ring"), [0, -0.0435, -0.001542] + FINGER_LENGTH_M * mirrored, atol=1e-6)
    np.testing.assert_allclose(allegro.keypoint_positions(q)[allegro.keypoint_index("wrist")], [0, 0, -0.095])


def test_index_tip_at_hand_computed_configuration(allegro: RobotHand) -> None:
    q = np.zeros(16)
    q[0], q[1] = 0.3, np.pi / 2  # abduct about the finger axis, then flex the proximal joint by 90 deg
    base = np.array([0, 0.0435, -0.001542])
    to_palm = Rotation.from_rotvec([-FIVE_DEG, 0, 0]).as_matrix()
    flexed_direction = to_palm @ [np.cos(0.3), np.sin(0.3), 0.0]
    expected = base + to_palm @ [0, 0, 0.0164] + (FINGER_LENGTH_M - 0.0164) * flexed_direction
    np.testing.assert_allclose(tip(allegro, q, "index"), expected, atol=1e-6)
    assert tip(allegro, q, "index")[0] > 0.1  # flexion swings the tip toward +x (palm normal)


def test_thumb_tip_against_a_hand_built_chain(allegro: RobotHand) -> None:
    q = np.zeros(16)
    q[12:16] = [0.9, 0.4, 0.7, 0.5]
    w, x, y, z = 0.477714, -0.521334, -0.521334, -0.477714
    rotation = Rotation.from_quat([x, y, z, w]).as_matrix()
    position = np.array([-0.0182, 0.019333, -0.045987])
    rotation = rotation @ Rotation.from_rotvec([-0.9, 0, 0]).as_matrix()  # joint 12 about -x
    position = position + rotation @ [-0.027, 0.005, 0.0399]
    rotation = rotation @ Rotation.from_rotvec([0, 0, 0.4]).as_matrix()  # joint 13 about +z
    position = position + rotation @ [0, 0, 0.0177]
    rotation = rotation @ Rotation.from_rotvec([0, 0.7, 0]).as_matrix()  # joint 14 about +y
    position = position + rotation @ [0, 0, 0.0514]
    rotation = rotation @ Rotation.from_rotvec([0, 0.5, 0]).as_matrix()  # joint 15 about +y
    position = position + rotation @ [0, 0, 0.0423]
    np.testing.assert_allclose(tip(allegro, q, "thumb"), position, atol=1e-6)


def test_jacobians_match_central_differences(allegro: RobotHand, rng: np.random.Generator) -> None:
    for _ in range(10):
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        kinematics = allegro.keypoint_kinematics(q)
        numeric = np.zeros_like(kinematics.jacobians)
        for j in range(16):
            step = np.zeros(16)
            step[j] = 1e-6
            numeric[:, :, j] = (allegro.keypoint_positions(q + step) - allegro.keypoint_positions(q - step)) / 2e-6
        assert np.abs(kinematics.jacobians - numeric).max() < 1e-6
        np.testing.assert_allclose(kinematics.positions_m, allegro.keypoint_positions(q))


def test_axes_give_the_second_derivatives(allegro: RobotHand, rng: np.random.Generator) -> None:
    q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
    k = allegro.n_joints
    positions, jacobians, axes = np.zeros((6, 3)), np.zeros((6, 3, k)), np.zeros((6, 3, k))
    allegro.keypoint_kinematics_into(q, positions, jacobians, axes)
    j, k_child = 13, 15  # joint 13 is an ancestor of joint 15 (thumb)
    assert allegro.ancestor_mask[j, k_child] and not allegro.ancestor_mask[k_child, j]
    thumb = allegro.fingertips["thumb"]
    analytic = np.cross(axes[thumb, :, j], jacobians[thumb, :, k_child])
    step = np.zeros(k)
    step[j] = 1e-6
    plus, minus = allegro.keypoint_kinematics(q + step), allegro.keypoint_kinematics(q - step)
    numeric = (plus.jacobians[thumb, :, k_child] - minus.jacobians[thumb, :, k_child]) / 2e-6
    np.testing.assert_allclose(analytic, numeric, atol=1e-7)


def test_joint_mapping_by_name_against_pinocchio_and_mujoco(allegro: RobotHand, rng: np.random.Generator) -> None:
    model = pin.buildModelFromUrdf(str(DATA / "allegro_right.urdf"))
    data = model.createData()
    mj_model = mujoco.MjModel.from_xml_path(str(DATA / "allegro_right.urdf"))
    mj_data = mujoco.MjData(mj_model)
    # The libraries disagree on order: Pinocchio walks the tree (index, thumb, middle, ring).
    assert [model.names[i] for i in range(1, 17)] != list(allegro.joint_names)
    assert [mj_model.joint(i).name for i in range(mj_model.njnt)] == list(allegro.joint_names)
    for _ in range(5):
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        q_pin = pin.neutral(model)
        for i, name in enumerate(allegro.joint_names):
            q_pin[model.idx_qs[model.getJointId(name)]] = q[i]
            mj_data.qpos[mj_model.joint(name).qposadr[0]] = q[i]
        np.testing.assert_allclose(allegro.to_pinocchio(q), q_pin)
        np.testing.assert_allclose(allegro.from_pinocchio(q_pin), q)
        pin.framesForwardKinematics(model, data, q_pin)
        mujoco.mj_kinematics(mj_model, mj_data)
        for link in ("link_3.0", "link_7.0", "link_11.0", "link_15.0"):
            ours = data.oMf[model.getFrameId(link)].translation
            np.testing.assert_allclose(mj_data.body(link).xpos, ours, atol=1e-9)
        for finger, link in (("index", "link_3.0_tip"), ("thumb", "link_15.0_tip")):
            np.testing.assert_allclose(tip(allegro, q, finger), data.oMf[model.getFrameId(link)].translation, atol=1e-12)


def test_check_and_clip(allegro: RobotHand) -> None:
    q = np.zeros(16)
    with pytest.raises(RespilotError, match=r"joint_12\.0 = 0\.0 is outside \[0\.263"):
        allegro.check_configuration(q)
    clipped = allegro.clip(q)
    assert clipped[12] == pytest.approx(0.263)
    allegro.check_configuration(clipped)
    bad = clipped.copy()
    bad[3] = np.nan
    with pytest.raises(RespilotError, match=r"joint_3\.0 = nan"):
        allegro.check_configuration(bad)
    with pytest.raises(RespilotError, match=r"shape \(16,\)"):
        allegro.check_configuration(np.zeros(15))


def test_unknown_names_list_the_known_ones(allegro: RobotHand) -> None:
    with pytest.raises(UnknownNameError, match=r"unknown joint 'joint_16\.0'; known: joint_0\.0, joint_1\.0"):
        allegro.joint_index("joint_16.0")
    with pytest.raises(UnknownNameError, match="unknown keypoint 'pinky_tip'.*index_tip"):
        allegro.keypoint_index("pinky_tip")
    with pytest.raises(UnknownNameError, match="unknown finger 'pinky'"):
        allegro.finger_slice("pinky")
    with pytest.raises(UnknownNameError, match="unknown robot hand 'shadow'.*allegro_right"):
        RobotHand.load("shadow")
    with pytest.raises(KeyError):  # also the built-in it extends
        allegro.joint_index("nope")


def _description(**changes: object) -> str:
    import yaml

    raw = yaml.safe_load((DATA / "allegro_right.yaml").read_text())
    raw["urdf"] = str(DATA / "allegro_right.urdf")
    for key, value in changes.items():
        if value is None:
            raw.pop(key)
        else:
            raw[key] = value
    return yaml.safe_dump(raw)


@pytest.mark.parametrize(
    ("changes", "error", "message"),
    [
        ({"keypoints": {"index_tip": {"frame": "link_3.0_fingertip"}}}, ModelError, "'link_3.0_fingertip' is not in URDF"),
        ({"palm_frame": "palm_link"}, ModelError, "palm frame 'palm_link'"),
        ({"joints": [f"joint_{i}.0" for i in range(15)] + ["joint_99.0"]}, HandDescriptionError, "'joint_15.0'.*not in joints"),
        (
            {
                "joints": [f"joint_{i}.0" for i in range(15)] + ["joint_99.0"],
                "fingers": {
                    "thumb": ["joint_12.0", "joint_13.0", "joint_14.0", "joint_99.0"],
                    "index": ["joint_0.0"],
                    "middle": ["joint_4.0"],
                    "ring": ["joint_8.0"],
                },
            },
            ModelError,
            "declares joint 'joint_99.0', which URDF .* lacks",
        ),
        (
            {"joints": [f"joint_{i}.0" for i in range(16)] + ["joint_3.0"]},
            HandDescriptionError,
            r"\['joint_3.0'\] more than once",
        ),
        ({"schema": 7}, HandDescriptionError, "schema must be 1, got 7"),
        ({"fingers": {"index": ["joint_0.0", "joint_2.0"]}}, HandDescriptionError, "contiguous"),
        ({"fingers": {"toe": ["joint_0.0"]}}, HandDescriptionError, "unknown finger 'toe'"),
        ({"keypoints": None}, HandDescriptionError, "missing required key 'keypoints'"),
        ({"limits": {"joint_1.0": [0.5, 0.2]}}, HandDescriptionError, "lower >= upper"),
        ({"limits": {"joint_1.0": [-1.0, 1.0]}}, ModelError, "exceed the URDF"),
        ({"colour": "red"}, HandDescriptionError, "unknown keys \\['colour'\\]"),
        ({"keypoints": {"tip": {"frame": "link_3.0_tip", "human": "toe_tip"}}}, HandDescriptionError, "'toe_tip'"),
    ],
)
def test_bad_hand_descriptions(tmp_path: Path, changes: dict, error: type, message: str) -> None:
    path = tmp_path / "hand.yaml"
    path.write_text(_description(**changes))
    with pytest.raises(error, match=message):
        RobotHand.from_files(DATA / "allegro_right.urdf", path)


def test_malformed_yaml_and_missing_files(tmp_path: Path) -> None:
    path = tmp_path / "hand.yaml"
    path.write_text("schema: 1\njoints: [a, b\n")
    with pytest.raises(HandDescriptionError, match="not valid YAML"):
        RobotHand.from_files(DATA / "allegro_right.urdf", path)
    path.write_text(_description())
    with pytest.raises(ModelError, match="does not exist"):
        RobotHand.from_files(tmp_path / "missing.urdf", path)
    with pytest.raises(HandDescriptionError, match="does not exist"):
        RobotHand.from_files(DATA / "allegro_right.urdf", tmp_path / "missing.yaml")
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="could not read URDF"):
        RobotHand.from_files(tmp_path / "broken.urdf", path)


TWO_FINGER_URDF = """<?xml version="1.0"?>
<robot name="pincer">
  <link name="palm"/>
  <link name="a1"/><link name="a2"/><link name="b1"/><link name="b2"/><link name="a_tip"/><link name="b_tip"/>
  <joint name="a_base" type="revolute"><parent link="palm"/><child link="a1"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-0.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="a_mid" type="revolute"><parent link="a1"/><child link="a2"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="a_tip_fixed" type="fixed"><parent link="a2"/><child link="a_tip"/><origin xyz="0 0 0.04" rpy="0 0 0"/></joint>
  <joint name="b_base" type="revolute"><parent link="palm"/><child link="b1"/>
    <origin xyz="0.03 -0.02 -0.03" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.0" effort="1" velocity="1"/></joint>
  <joint name="b_mid" type="revolute"><parent link="b1"/><child link="b2"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="b_tip_fixed" type="fixed"><parent link="b2"/><child link="b_tip"/><origin xyz="0 0 0.04" rpy="0 0 0"/></joint>
</robot>
"""

TWO_FINGER_YAML = """
schema: 1
name: pincer
urdf: pincer.urdf
palm_frame: palm
joints: [b_base, b_mid, a_base, a_mid]
fingers: {thumb: [b_base, b_mid], index: [a_base, a_mid]}
keypoints:
  wrist: {frame: palm, offset_m: [0, 0, -0.05], human: wrist}
  thumb_tip: {frame: b_tip, human: thumb_tip, finger: thumb}
  index_tip: {frame: a_tip, human: index_tip, finger: index}
"""


@pytest.fixture
def pincer(tmp_path: Path) -> RobotHand:
    (tmp_path / "pincer.urdf").write_text(TWO_FINGER_URDF)
    (tmp_path / "pincer.yaml").write_text(TWO_FINGER_YAML)
    return RobotHand.from_files(tmp_path / "pincer.urdf", tmp_path / "pincer.yaml")


def test_any_hand_is_a_urdf_plus_a_description(pincer: RobotHand, rng: np.random.Generator) -> None:
    assert pincer.joint_names == ("b_base", "b_mid", "a_base", "a_mid")
    assert pincer.fingers == {"thumb": slice(0, 2), "index": slice(2, 4)}
    np.testing.assert_allclose(pincer.lower_rad, [-1.0, 0.0, -0.5, 0.0])
    q = np.array([0.0, 0.0, np.pi / 2, 0.0])
    np.testing.assert_allclose(pincer.keypoint_positions(q)[2], [0.09, 0.02, 0.0], atol=1e-12)
    for _ in range(3):
        q = rng.uniform(pincer.lower_rad, pincer.upper_rad)
        kinematics = pincer.keypoint_kinematics(q)
        for j in range(4):
            step = np.zeros(4)
            step[j] = 1e-6
            numeric = (pincer.keypoint_positions(q + step) - pincer.keypoint_positions(q - step)) / 2e-6
            assert np.abs(kinematics.jacobians[:, :, j] - numeric).max() < 1e-6
