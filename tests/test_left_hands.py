"""Left hands, by mirror symmetry: a left operator on the right Allegro, and on the left Allegro (the right one's
mirror image); the left hand's kinematics, files, calibration, constrained pipeline and simulated hand."""

from __future__ import annotations

import importlib.util
import xml.etree.ElementTree as ElementTree
from importlib import resources
from pathlib import Path
from types import ModuleType

import msgspec
import numpy as np
import pinocchio as pin
import pytest
import yaml

from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.design import design_parameters
from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.config import ResGPConfig
from respilot.errors import ModelError
from respilot.factory import build_pipeline, build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.human_inverse import glove_angles_from_keypoints
from respilot.hands.mirror import LEFT_FROM_RIGHT, mirror_points, mirror_urdf
from respilot.hands.robot import RobotHand, builtin_hands
from tests.conftest import random_rotation

ROOT = Path(__file__).parents[1]
HANDS = Path(str(resources.files("respilot.hands").joinpath("data")))
LIBRARIES = Path(str(resources.files("respilot.calibration").joinpath("data")))
TIP_FRAMES = {"index": "link_3.0_tip", "middle": "link_7.0_tip", "ring": "link_11.0_tip", "thumb": "link_15.0_tip"}
UNCALIBRATED = ("hkvm", "dexpilot", "ik")
SOLVER_TOL_RAD = 1e-6


@pytest.fixture(scope="module")
def left() -> RobotHand:
    return RobotHand.load("allegro_left")


@pytest.fixture(scope="module")
def operators() -> tuple[list[HandFrame], list[HandFrame], list[HandFrame]]:
    """A right operator's trajectory as keypoints in a camera frame, the mirror image (a left operator) and both
    canonicalised: (right frames, left frames, left frames with glove angles derived from its keypoints)."""
    rng = np.random.default_rng(7)
    t_s, angles = benchmark_trajectory(40, seed=2)
    camera_from_palm = random_rotation(rng)
    camera = HumanHand(0.185, 0.083).keypoints(angles) @ camera_from_palm.T + [0.05, -0.12, 0.6]
    normal = rng.normal(size=3)
    reflection = np.eye(3) - 2 * np.outer(normal, normal) / (normal @ normal)  # a mirror, in the camera frame
    camera_left = camera @ reflection.T
    right = [HandFrame.from_keypoints(c, float(t), side="right") for c, t in zip(camera, t_s, strict=True)]
    left = [HandFrame.from_keypoints(c, float(t), side="left") for c, t in zip(camera_left, t_s, strict=True)]
    with_angles = [
        HandFrame(f.timestamp_s, glove_angles_from_keypoints(c, side="left"), f.keypoints_palm_m)
        for f, c in zip(left, camera_left, strict=True)
    ]
    return right, left, with_angles


def _run(method: str, hand: RobotHand, frames: list[HandFrame], recorded_angles_rad: np.ndarray | None = None) -> np.ndarray:
    retargeter = build_retargeter(method, hand, recorded_angles_rad=recorded_angles_rad)
    return np.array([retargeter.retarget(frame).q for frame in frames])


def _urdf_tips(hand: RobotHand, q: np.ndarray) -> np.ndarray:
    """Fingertip frame origins in the URDF's own root frame (Pinocchio alone, no respilot mirroring)."""
    model = hand.pinocchio_model
    data = model.createData()
    pin.framesForwardKinematics(model, data, hand.to_pinocchio(q))
    return np.array([data.oMf[model.getFrameId(TIP_FRAMES[f])].translation for f in TIP_FRAMES])


def _tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_allegro_left", ROOT / "tools" / "make_allegro_left.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# ------------------------------------------------------------------------------------------ the model
def test_the_left_hand_is_built_in_and_its_files_are_what_the_tool_writes(left: RobotHand) -> None:
    assert {"allegro_left", "allegro_right"} <= set(builtin_hands())
    assert left.side == "left" and left.description.side == "left" and RobotHand.load("allegro_right").side == "right"
    np.testing.assert_array_equal(left.canonical_from_palm, np.diag([1.0, -1.0, 1.0]))
    tool = _tool()
    for out, source, make in tool.OUTPUTS:
        assert out.read_text() == make(source.read_text()), f"{out.name} is stale: run python tools/make_allegro_left.py"


def test_forward_kinematics_is_the_mirror_image_for_random_q(
    allegro: RobotHand, left: RobotHand, rng: np.random.Generator
) -> None:
    """Every link frame of the left URDF is the right one's reflected (origin M t, rotation M R M), and the
    canonical keypoints, Jacobians and joint axes respilot computes are the right hand's."""
    right_model, left_model = allegro.pinocchio_model, left.pinocchio_model
    right_data, left_data = right_model.createData(), left_model.createData()
    bodies = [f.name for f in right_model.frames if f.type == pin.FrameType.BODY]
    n, k = allegro.n_joints, len(allegro.keypoint_names)
    worst_m, worst_rot, worst_jac = 0.0, 0.0, 0.0
    for _ in range(200):
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        pin.framesForwardKinematics(right_model, right_data, allegro.to_pinocchio(q))
        pin.framesForwardKinematics(left_model, left_data, left.to_pinocchio(q))
        for name in bodies:
            a, b = right_data.oMf[right_model.getFrameId(name)], left_data.oMf[left_model.getFrameId(name)]
            worst_m = max(worst_m, float(np.abs(LEFT_FROM_RIGHT @ a.translation - b.translation).max()))
            worst_rot = max(worst_rot, float(np.abs(LEFT_FROM_RIGHT @ a.rotation @ LEFT_FROM_RIGHT - b.rotation).max()))
        out = [(np.empty((k, 3)), np.zeros((k, 3, n)), np.zeros((k, 3, n))) for _ in range(2)]
        allegro.keypoint_kinematics_into(q, *out[0])
        left.keypoint_kinematics_into(q, *out[1])
        for ours, theirs in zip(out[0], out[1], strict=True):
            worst_jac = max(worst_jac, float(np.abs(ours - theirs).max()))
        np.testing.assert_allclose(left.keypoint_positions(q), out[1][0], atol=1e-15)
    assert worst_m < 1e-9 and worst_rot < 1e-9 and worst_jac < 1e-12, (worst_m, worst_rot, worst_jac)
    assert len(bodies) == 21


def test_the_joint_axes_against_wonik_robotics_left_hand(left: RobotHand) -> None:
    """The same q mirrors every joint; Wonik's published left hand turns the three finger abductions the other way
    (axis +z, as on the right hand) and agrees on the rest, the thumb base's placement included."""
    root = ElementTree.parse(HANDS / "allegro_left.urdf").getroot()
    axes = {}
    for joint in root.iter("joint"):
        axis = joint.find("axis")
        if axis is not None:
            axes[joint.get("name")] = axis.get("xyz")
    assert [axes[f"joint_{i}.0"] for i in (0, 4, 8)] == ["0 0 -1"] * 3  # Wonik's left hand: +z (a driver negates these)
    assert [axes[f"joint_{i}.0"] for i in (1, 2, 3, 5, 6, 7, 9, 10, 11, 14, 15)] == ["0 1 0"] * 11
    assert axes["joint_12.0"] == "1 0 0" and axes["joint_13.0"] == "0 0 -1"  # as Wonik's left hand (the right's: -x, +z)
    model = left.pinocchio_model
    thumb = model.jointPlacements[model.getJointId("joint_12.0")]
    quaternion = pin.Quaternion(thumb.rotation)
    np.testing.assert_allclose(
        [quaternion.w, quaternion.x, quaternion.y, quaternion.z], [0.477714, 0.521334, -0.521334, 0.477714], atol=1e-5
    )
    np.testing.assert_allclose(thumb.translation, [-0.0182, -0.019333, -0.045987], atol=1e-12)
    index = model.jointPlacements[model.getJointId("joint_0.0")].translation
    np.testing.assert_allclose(index, [0.0, -0.0435, -0.001542], atol=1e-12)  # the index toward -y, as the thumb


def test_mirroring_refuses_what_it_cannot_mirror() -> None:
    with pytest.raises(ModelError, match="not valid URDF XML"):
        mirror_urdf("<robot", name="x")
    with pytest.raises(ModelError, match="root element is <sdf>"):
        mirror_urdf("<sdf/>", name="x")
    with pytest.raises(ModelError, match="meshes"):
        mirror_urdf(
            '<robot name="r"><link name="a"><visual><geometry><mesh filename="a.stl"/></geometry></visual></link></robot>',
            name="x",
        )
    with pytest.raises(ModelError, match=r"<origin xyz>: expected three numbers, got '1 2'"):
        mirror_urdf('<robot name="r"><joint name="j"><origin xyz="1 2"/></joint></robot>', name="x")
    with pytest.raises(ModelError, match=r"shape \(\.\.\., 3\)"):
        mirror_points(np.zeros((4, 2)))
    text = mirror_urdf(
        '<robot name="r"><joint name="j"><origin xyz="1 -2.5e-3 +3" rpy="-0 0.1 -0.2"/><axis xyz="1 1 0"/></joint></robot>',
        name="l",
    )
    assert (
        text == '<robot name="l"><joint name="j"><origin xyz="1 2.5e-3 +3" rpy="0 0.1 0.2"/><axis xyz="-1 1 0"/></joint></robot>'
    )


# -------------------------------------------------------------------------------------- retargeting
@pytest.mark.parametrize("method", UNCALIBRATED)
def test_a_left_operator_drives_the_right_hand_as_the_right_operator_does(
    allegro: RobotHand, operators: tuple[list[HandFrame], list[HandFrame], list[HandFrame]], method: str
) -> None:
    right, left, with_angles = operators
    for a, b in zip(right, left, strict=True):
        assert b.keypoints_palm_m is not None and a.keypoints_palm_m is not None
        np.testing.assert_allclose(b.keypoints_palm_m, a.keypoints_palm_m, atol=1e-12)
    q_right = _run(method, allegro, right)
    np.testing.assert_allclose(_run(method, allegro, left), q_right, atol=SOLVER_TOL_RAD)
    np.testing.assert_allclose(_run(method, allegro, with_angles), q_right, atol=SOLVER_TOL_RAD)


@pytest.mark.parametrize("method", UNCALIBRATED)
def test_a_left_operator_drives_the_left_hand_into_the_mirror_image(
    allegro: RobotHand, left: RobotHand, operators: tuple[list[HandFrame], list[HandFrame], list[HandFrame]], method: str
) -> None:
    right_frames, left_frames, _ = operators
    q_right, q_left = _run(method, allegro, right_frames), _run(method, left, left_frames)
    np.testing.assert_allclose(q_left, q_right, atol=SOLVER_TOL_RAD)
    worst = max(
        float(np.abs(_urdf_tips(left, b) - mirror_points(_urdf_tips(allegro, a))).max())
        for a, b in zip(q_right, q_left, strict=True)
    )
    assert worst < 1e-6, worst  # q to solver tolerance; the URDFs' fingertips mirror each other exactly for one q
    assert np.ptp(q_right, axis=0).max() > 0.5  # the trajectory moves the hands


def test_joint_mapping_on_the_left_hand(allegro: RobotHand, left: RobotHand, operators: tuple[list[HandFrame], ...]) -> None:
    _, _, with_angles = operators
    recorded = np.stack([f.glove_angles_rad for f in with_angles if f.glove_angles_rad is not None])
    q_right = _run("joint", allegro, with_angles, recorded_angles_rad=recorded)
    np.testing.assert_array_equal(_run("joint", left, with_angles, recorded_angles_rad=recorded), q_right)


# ------------------------------------------------------------------------------ calibration, pipeline
def test_the_left_pose_library_is_the_right_ones_poses(allegro: RobotHand, left: RobotHand) -> None:
    library = load_pose_library(hand=left)  # the hand's own shipped library by default
    right = load_pose_library(hand=allegro)
    assert (library.id, library.hand, right.id) == ("allegro_left_v2", "allegro_left", "allegro_right_v2")
    for a, b in zip(right.poses, library.poses, strict=True):
        assert (a.id, a.active_fingers, a.instruction) == (b.id, b.active_fingers, b.instruction)
        np.testing.assert_array_equal(a.robot_q_rad, b.robot_q_rad)
        np.testing.assert_array_equal(a.human_angles_rad, b.human_angles_rad)
    # the pose design sees the left hand as the right one (its full run reproduces the library: see docs/hands.md)
    ours, theirs = design_parameters(left), design_parameters(allegro)
    assert ours.tip_radius_m == theirs.tip_radius_m and ours.chains == theirs.chains
    np.testing.assert_allclose([ours.palm.lower, ours.palm.upper], [theirs.palm.lower, theirs.palm.upper], atol=1e-12)
    for pose, target in theirs.thumb_targets_m.items():
        np.testing.assert_array_equal(ours.thumb_targets_m[pose], target)


def _calibration(hand: RobotHand) -> Calibration:
    library = load_pose_library(hand=hand)
    operator = SyntheticOperator(name="left-test", hand_length_m=0.185, hand_breadth_m=0.083, seed=4)
    defaults = ResGPConfig()
    settings = msgspec.structs.replace(defaults, gp=msgspec.structs.replace(defaults.gp, restarts=1))  # fast
    return calibrate(
        operator.calibrate(library), hand, library, operator={"name": operator.name}, settings=settings, direct_gp=False
    )


def test_res_gp_calibrates_on_the_left_hand_and_the_constrained_pipeline_stays_symmetric(
    allegro: RobotHand, left: RobotHand, operators: tuple[list[HandFrame], ...]
) -> None:
    right_frames, left_frames, _ = operators
    calibrations = {"right": _calibration(allegro), "left": _calibration(left)}
    assert calibrations["left"].hand_name == "allegro_left" and calibrations["left"].library_id == "allegro_left_v2"
    np.testing.assert_allclose(calibrations["left"].base_q_rad, calibrations["right"].base_q_rad, atol=SOLVER_TOL_RAD)
    runs = {}
    for side, hand, frames in (("right", allegro, right_frames), ("left", left, left_frames)):
        pipeline = build_pipeline(build_retargeter("resgp", hand, calibration=calibrations[side]), constrained=("index",))
        results = [pipeline.compute_desired_q(frame) for frame in frames]
        q_c = np.array([r.q_c for r in results])
        assert np.isfinite(q_c).all() and (q_c >= hand.lower_rad).all() and (q_c <= hand.upper_rad).all()
        assert max(r.constraint_residual_m for r in results) < 1e-5
        tips = np.array([_urdf_tips(hand, q) for q in q_c])
        np.testing.assert_allclose(np.linalg.norm(tips[:, 0] - tips[:, 3], axis=-1), 0.01, atol=1e-5)  # index on the thumb
        runs[side] = q_c, tips
    # the GP fits see inputs equal to the last bit, not beyond: the two hands agree to the fitter's precision
    assert np.abs(runs["left"][0] - runs["right"][0]).max() < 1e-3
    assert np.abs(runs["left"][1] - mirror_points(runs["right"][1])).max() < 1e-4


# ------------------------------------------------------------------------------------- the simulation
def test_the_left_simulated_hand_compiles_and_mirrors_the_right_one(
    allegro: RobotHand, left: RobotHand, rng: np.random.Generator
) -> None:
    pytest.importorskip("mujoco")
    from respilot.sim.hand_model import build_hand_spec
    from respilot.sim.simulation import HandSimulation

    sims = {side: HandSimulation(hand, build_hand_spec(hand, "palm_up")) for side, hand in (("right", allegro), ("left", left))}
    assert sims["left"].model.njnt == 16 and sims["left"].model.ngeom == sims["right"].model.ngeom == 21
    sims["left"].reset()
    assert sims["left"].data.ncon == 0  # no contact at rest
    worst_sites, worst_mirror = 0.0, 0.0
    for _ in range(200):
        q = rng.uniform(left.lower_rad, left.upper_rad)
        for sim in sims.values():
            sim.reset(q)
        sites = sims["left"].keypoints_palm_m()  # the URDF's palm frame: the mirror image
        worst_sites = max(worst_sites, float(np.abs(sites @ left.canonical_from_palm.T - left.keypoint_positions(q)).max()))
        worst_mirror = max(worst_mirror, float(np.abs(mirror_points(sims["right"].keypoints_palm_m()) - sites).max()))
    assert worst_sites < 1e-6 and worst_mirror < 1e-9, (worst_sites, worst_mirror)
    # gravity lies in the mirror plane when palm up: the PD loop moves both hands alike
    target = allegro.clip(np.array([0.2, 0.8, 0.6, 0.4] * 3 + [0.9, 0.4, 0.5, 0.3]))
    for sim in sims.values():
        sim.reset()
        for _tick in range(60):
            sim.step(target)
    assert np.abs(sims["left"].q - sims["right"].q).max() < 1e-9
    assert np.abs(sims["left"].q - target).max() < 0.1


def test_the_left_description_says_left() -> None:
    raw = yaml.safe_load((HANDS / "allegro_left.yaml").read_text())
    right = yaml.safe_load((HANDS / "allegro_right.yaml").read_text())
    assert raw.pop("side") == "left" and right.pop("side") == "right"
    assert {k: v for k, v in raw.items() if k not in ("name", "urdf")} == {
        k: v for k, v in right.items() if k not in ("name", "urdf")
    }
    assert (LIBRARIES / "allegro_left_v2.yaml").is_file()
