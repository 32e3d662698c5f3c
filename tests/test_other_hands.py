"""Other hands end to end: two hands made here from the Allegro (all lengths x 1.15; without its ring finger) get
a designed pose library, a synthetic operator's calibration, and every method retargets onto them."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ElementTree
from importlib import resources
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
import yaml

from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.design import DesignedLibrary, design_library, design_parameters, write_library
from respilot.calibration.design.solver import RobotSide
from respilot.calibration.file import load_calibration
from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.cli import main
from respilot.config import HKVMConfig, ResGPConfig, load_config, load_preset_dict
from respilot.errors import ConfigError
from respilot.factory import build_retargeter, with_epochs
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.hkvm import HKVMRetargeter

DATA = Path(str(resources.files("respilot.hands").joinpath("data")))
SCALE = 1.15
HUMAN_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}
TRI_VECTORS = [
    ["index_tip", "thumb_tip"],
    ["middle_tip", "thumb_tip"],
    ["middle_tip", "index_tip"],
    ["wrist", "thumb_tip"],
    ["wrist", "index_tip"],
    ["wrist", "middle_tip"],
]
RING_LINKS = {"link_8.0", "link_9.0", "link_10.0", "link_11.0", "link_11.0_tip"}


def _scale_numbers(text: str, k: float) -> str:
    return " ".join(f"{k * float(v):.9g}" for v in text.split())


def rescaled_allegro(folder: Path, k: float = SCALE, name: str = "allegro_large") -> tuple[Path, Path]:
    """The Allegro with every length (joint and collision origins, boxes, spheres, keypoint offsets) times ``k``."""
    root = ElementTree.parse(DATA / "allegro_right.urdf").getroot()
    for origin in root.iter("origin"):
        origin.set("xyz", _scale_numbers(origin.get("xyz", "0 0 0"), k))
    for box in root.iter("box"):
        box.set("size", _scale_numbers(box.get("size", ""), k))
    for sphere in root.iter("sphere"):
        sphere.set("radius", _scale_numbers(sphere.get("radius", ""), k))
    description = yaml.safe_load((DATA / "allegro_right.yaml").read_text())
    description.update(name=name, urdf=f"{name}.urdf")
    for spec in description["keypoints"].values():
        if "offset_m" in spec:
            spec["offset_m"] = [k * v for v in spec["offset_m"]]
    return _write_hand(folder, name, root, description)


def three_fingered_allegro(folder: Path, name: str = "tri") -> tuple[Path, Path]:
    """The Allegro without its ring finger (its links, joints, finger and tip keypoint removed)."""
    root = ElementTree.parse(DATA / "allegro_right.urdf").getroot()
    for element in list(root):
        child = element.find("child")
        if (element.tag == "link" and element.get("name") in RING_LINKS) or (
            element.tag == "joint" and child is not None and child.get("link") in RING_LINKS
        ):
            root.remove(element)
    description = yaml.safe_load((DATA / "allegro_right.yaml").read_text())
    description.update(name=name, urdf=f"{name}.urdf")
    ring = description["fingers"].pop("ring")
    description["joints"] = [j for j in description["joints"] if j not in ring]
    del description["keypoints"]["ring_tip"]
    return _write_hand(folder, name, root, description)


def _write_hand(folder: Path, name: str, urdf: ElementTree.Element, description: dict[str, Any]) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    ElementTree.ElementTree(urdf).write(folder / f"{name}.urdf")
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(description, sort_keys=False))
    return folder / f"{name}.urdf", folder / f"{name}.yaml"


def preset_for(hand: RobotHand, method: str, folder: Path) -> Path:
    """The shipped preset of ``method`` rewritten for ``hand``: its name, and only the hand's keypoints and fingers."""
    raw, _ = load_preset_dict(method)
    raw = dict(raw, hand=hand.name)
    if "vectors" in raw:
        raw["vectors"] = [v for v in raw["vectors"] if set(v) <= set(hand.keypoint_names)]
    if "fingers" in raw:
        raw["fingers"] = {f: spec for f, spec in raw["fingers"].items() if f in hand.fingers}
    path = folder / f"{hand.name}_{method}.yaml"
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return path


class OtherHand:
    """A hand made here, its designed library (through the file) and a synthetic operator's calibration."""

    def __init__(self, folder: Path, files: tuple[Path, Path], settings: ResGPConfig) -> None:
        self.folder = folder
        self.urdf, self.yaml = files
        self.hand = RobotHand.from_files(*files)
        self.designed: DesignedLibrary = design_library(self.hand, library_id=f"{self.hand.name}_v1")
        self.library_path = write_library(self.designed, folder / f"{self.hand.name}_v1.yaml")
        self.library: PoseLibrary = load_pose_library(self.library_path, hand=self.hand)
        operator = SyntheticOperator(name="other-hands", hand_length_m=0.185, hand_breadth_m=0.083, seed=4)
        self.calibration: Calibration = calibrate(
            operator.calibrate(self.library), self.hand, self.library, operator={"name": operator.name}, settings=settings
        )


@pytest.fixture(scope="module")
def large(tmp_path_factory: pytest.TempPathFactory) -> OtherHand:
    folder = tmp_path_factory.mktemp("large")
    return OtherHand(folder, rescaled_allegro(folder), ResGPConfig())


@pytest.fixture(scope="module")
def tri(tmp_path_factory: pytest.TempPathFactory) -> OtherHand:
    folder = tmp_path_factory.mktemp("tri")
    files = three_fingered_allegro(folder)
    settings = ResGPConfig(base=HKVMConfig(vectors=tuple((a, b) for a, b in TRI_VECTORS)))
    return OtherHand(folder, files, settings)


@pytest.fixture(params=["large", "tri"])
def other(request: pytest.FixtureRequest) -> OtherHand:
    return request.getfixturevalue(request.param)  # type: ignore[no-any-return]


# --------------------------------------------------------------------------------------- the libraries
def test_each_hand_gets_the_poses_it_can_have(large: OtherHand, tri: OtherHand) -> None:
    allegro_ids = [p.id for p in load_pose_library("allegro_right_v2").poses]
    assert [p.id for p in large.library.poses] == allegro_ids and large.designed.left_out == ()
    tri_ids = [p.id for p in tri.library.poses]
    assert tri_ids == [i for i in allegro_ids if "ring" not in i and i != "quadpod"] and len(tri_ids) == 20
    assert tri.designed.left_out == ("quadpod: 'tri' has no ring tip",)
    assert tri.library.pose("spread").active_fingers == ("thumb", "index")
    assert tri.library.pose("fist").active_fingers == ("thumb", "index", "middle")
    for other_hand in (large, tri):
        assert other_hand.library.hand == other_hand.hand.name and other_hand.library.id == f"{other_hand.hand.name}_v1"
        for finger in other_hand.hand.fingers:
            assert len(other_hand.library.poses_for(finger)) >= 8, finger


def test_the_rescaled_hands_numbers_come_from_its_urdf(large: OtherHand, allegro: RobotHand, tmp_path: Path) -> None:
    parameters = large.designed.parameters
    assert parameters.source == "derived"
    assert parameters.tip_radius_m == pytest.approx(dict.fromkeys(large.hand.fingertips, 0.012 * SCALE), abs=1e-12)
    assert parameters.touch_m("thumb", "index") == pytest.approx(0.0276, abs=1e-12)
    assert parameters.palm.front_x == pytest.approx(0.0111 * SCALE, abs=1e-12)
    # the same rules on the unscaled Allegro (a copy: no design file) give targets 1.15 times closer
    unscaled = RobotHand.from_files(*rescaled_allegro(tmp_path, 1.0, "allegro_copy"))
    plain = design_parameters(unscaled)
    for pose, target in parameters.thumb_targets_m.items():
        np.testing.assert_allclose(target, SCALE * plain.thumb_targets_m[pose], atol=1e-9)
    for finger, relaxed in parameters.relaxed_rad.items():
        np.testing.assert_allclose(relaxed, plain.relaxed_rad[finger])  # angles do not scale


def test_the_pinch_poses_pinch(other: OtherHand) -> None:
    hand, library, parameters = other.hand, other.library, other.designed.parameters
    human = HumanHand(library.human_hand_length_m, library.human_hand_breadth_m)
    touch = 2 * parameters.tip_radius_m["thumb"]
    pinched = [f for f in ("index", "middle", "ring") if f in hand.fingers]
    links = RobotSide(hand, parameters)
    for finger in pinched:
        distances = []
        for where in ("near", "half", "far"):
            pose = library.pose(f"pinch_{finger}_{where}")
            tips = hand.keypoint_positions(pose.robot_q_rad)
            thumb, tip = tips[hand.fingertips["thumb"]], tips[hand.fingertips[finger]]
            assert np.linalg.norm(thumb - tip) == pytest.approx(touch, abs=1e-4), pose.id  # the spheres touch
            assert min(thumb[0], tip[0]) >= parameters.palm_x_m(finger) - 1e-4  # clear of the palm
            keypoints = human.keypoints(pose.human_angles_rad)
            assert np.linalg.norm(keypoints[4] - keypoints[HUMAN_TIPS[finger]]) == pytest.approx(0.012, abs=1e-4), pose.id
            apart = np.linalg.norm(
                links.link_points(pose.robot_q_rad, "thumb")[:, None] - links.link_points(pose.robot_q_rad, finger)[None], axis=-1
            )
            assert apart.min() >= parameters.link_clearance_m("thumb", finger) - 1e-4, pose.id  # the links do not interpenetrate
            margin = np.minimum(pose.robot_q_rad - hand.lower_rad, hand.upper_rad - pose.robot_q_rad)
            assert margin.min() >= 0.03 - 1e-4, pose.id  # 0.03 rad inside the limits (angles rounded to 0.001 deg)
            distances.append(float(np.linalg.norm((thumb + tip) / 2)))
        assert distances[0] < distances[1] < distances[2], (finger, distances)
    grasp = library.pose("tripod")
    tips = hand.keypoint_positions(grasp.robot_q_rad)
    for finger in ("index", "middle"):
        gap = np.linalg.norm(tips[hand.fingertips["thumb"]] - tips[hand.fingertips[finger]])
        assert parameters.link_clearance_m("thumb", finger) - 1e-4 <= gap <= 1.5 * touch + 1e-4  # together, not through


# ------------------------------------------------------------------------------------- calibration
def test_res_gp_reproduces_the_poses_from_a_cold_start(other: OtherHand) -> None:
    hand, calibration = other.hand, other.calibration
    retargeter = build_retargeter("resgp", hand, calibration=calibration)
    worst = 0.0
    for sample in calibration.samples:
        retargeter.reset()
        q = retargeter.retarget(sample.frame()).q
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            worst = max(worst, float(np.abs(q[joints] - sample.robot_q_rad[joints]).max()))
    assert worst < 0.05, worst
    assert len(calibration.samples) == len(other.library)


def test_every_method_returns_finite_in_limit_configurations(other: OtherHand) -> None:
    hand, calibration = other.hand, other.calibration
    _, angles = benchmark_trajectory(1200, seed=1)
    frames = [HandFrame(0.01 * i, a) for i, a in enumerate(angles[::40])]
    base = load_config(preset_for(hand, "hkvm", other.folder))
    built = {
        method: build_retargeter(method, hand, preset=preset_for(hand, method, other.folder), calibration=calibration)
        for method in ("joint", "ik", "hkvm", "dexpilot")
    }
    built["gp"] = build_retargeter("gp", hand, calibration=calibration)
    built["resgp"] = build_retargeter("resgp", hand, calibration=calibration)
    built["nn"] = build_retargeter(with_epochs(load_config("nn"), 200), hand, calibration=calibration)
    resnn = msgspec.structs.replace(with_epochs(load_config("resnn"), 200), base=base)
    built["resnn"] = build_retargeter(resnn, hand, calibration=calibration)
    for method, retargeter in built.items():
        outputs = np.array([retargeter.retarget(frame).q for frame in frames])
        assert outputs.shape == (len(frames), hand.n_joints), method
        assert np.isfinite(outputs).all(), method
        assert (outputs >= hand.lower_rad - 1e-12).all() and (outputs <= hand.upper_rad + 1e-12).all(), method
        assert np.ptp(outputs, axis=0).max() > 0.1, method  # it follows the motion, not a constant


# ------------------------------------------------------------------------- presets for another hand
def test_a_preset_naming_a_missing_keypoint_says_which(tri: OtherHand) -> None:
    hand = tri.hand
    keypoints = r"\(unknown keypoint 'ring_tip'; its keypoints: wrist, palm, thumb_tip, index_tip, middle_tip\)"
    lacks = "use robot keypoint 'ring_tip', which hand 'tri' lacks"
    with pytest.raises(ConfigError, match=rf"^preset 'hkvm': the keypoint vectors {lacks} {keypoints}"):
        build_retargeter("hkvm", hand)  # the shipped preset, as --method hkvm loads it
    path = tri.folder / "dexpilot_as_shipped.yaml"
    path.write_text(yaml.safe_dump(load_preset_dict("dexpilot")[0]))
    with pytest.raises(ConfigError, match=re.escape(f"preset '{path}': the keypoint vectors {lacks}")):
        build_retargeter("dexpilot", hand, preset=path)
    with pytest.raises(ConfigError, match=rf"^the keypoint vectors {lacks}"):  # settings made in code: no preset to name
        HKVMRetargeter(hand, HKVMConfig())
    samples = tri.calibration.samples
    with pytest.raises(ConfigError, match=rf"^the keypoint vectors {lacks}"):
        calibrate(samples, hand, tri.library, operator={"name": "x"}, settings=load_config("resgp"))


def test_a_preset_over_the_hands_own_keypoints_works(tri: OtherHand) -> None:
    hand = tri.hand
    path = tri.folder / "tri_hkvm_own.yaml"
    path.write_text(yaml.safe_dump({"method": "hkvm", "hand": "tri", "vectors": TRI_VECTORS}))
    retargeter = build_retargeter("hkvm", hand, preset=path)
    assert retargeter.config.vectors == tuple(tuple(v) for v in TRI_VECTORS)
    pinch = tri.library.pose("pinch_index_far")
    q = retargeter.retarget(HandFrame(0.0, pinch.human_angles_rad)).q
    tips = hand.keypoint_positions(q)
    assert np.isfinite(q).all() and np.linalg.norm(tips[hand.fingertips["thumb"]] - tips[hand.fingertips["index"]]) < 0.05


# ---------------------------------------------------------------------------------------- the command
def test_the_commands_design_and_calibrate_another_hand(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf, description = three_fingered_allegro(tmp_path)
    library = tmp_path / "tri_v1.yaml"
    hand_options = ["--urdf", str(urdf), "--hand-yaml", str(description)]
    assert main(["calibration-poses", "--out", str(library), *hand_options]) == 0
    output = capsys.readouterr()
    assert "designed 20 poses for tri (labelled poses per finger: index 12, middle 11, thumb 16)" in output.out
    assert "left out: quadpod: 'tri' has no ring tip" in output.err
    hand = RobotHand.from_files(urdf, description)
    assert load_pose_library(library, hand=hand).id == "tri_v1"
    calibration = tmp_path / "op.json"
    command = ["calibrate", "--synthetic", "--library", str(library), *hand_options, "--out", str(calibration), "--quiet"]
    assert main(command) == 2  # the shipped resgp preset's HKVM base matches the ring fingertip
    assert "preset 'resgp': the keypoint vectors use robot keypoint 'ring_tip', which hand 'tri' lacks" in capsys.readouterr().err
    own = tmp_path / "tri_resgp.yaml"
    own.write_text(yaml.safe_dump({"method": "resgp", "base": {"method": "hkvm", "hand": "tri", "vectors": TRI_VECTORS}}))
    assert main([*command, "--preset", str(own)]) == 0
    restored = load_calibration(calibration, hand=hand)
    assert restored.library_id == "tri_v1" and len(restored.samples) == 20
