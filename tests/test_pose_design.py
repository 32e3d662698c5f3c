"""The calibration pose design (respilot.calibration.design): the Allegro's shipped library regenerates from its
URDF, description and design file; the hand-specific numbers come from the hand; the builder's rules and errors."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml

from respilot.calibration.design import DesignedLibrary, design_library, design_parameters, write_library
from respilot.calibration.design.geometry import joint_roles
from respilot.calibration.poses import load_pose_library
from respilot.errors import HandDescriptionError, UnknownNameError
from respilot.hands.description import HandDescription
from respilot.hands.robot import RobotHand
from tests.test_other_hands import rescaled_allegro, three_fingered_allegro

COMMITTED = Path(str(resources.files("respilot.calibration").joinpath("data"))) / "allegro_right_v2.yaml"
ROUNDING_RAD = float(np.deg2rad(0.001))  # the library stores angles rounded to 0.001 deg


@pytest.fixture(scope="module")
def designed() -> DesignedLibrary:
    return design_library(RobotHand.load("allegro_right"), library_id="allegro_right_v2")


def test_the_allegro_library_regenerates_from_its_design(designed: DesignedLibrary) -> None:
    """Same poses, labels and texts as the committed file; every angle within 1e-6 rad of it but for a rounding digit.

    Exact agreement depends on BLAS threading: the committed file was written with multi-threaded OpenBLAS (the
    old tool imported numpy before respilot), the tests run single-threaded, and SLSQP's linear algebra then
    differs in the last bits. The unrounded solutions move by up to 8.7e-6 rad (SLSQP stops at ftol 1e-12 in
    flat valleys), so a stored angle can round to the neighbouring 0.001 deg (1.7e-5 rad): here 2 of the 864
    do (expected 1.3). The test allows one rounding step on at most 1 % of the angles, 1e-6 rad on all others;
    with the old tool's threading the file comes out byte-identical.
    """
    committed = yaml.safe_load(COMMITTED.read_text())
    document = designed.document
    assert designed.left_out == ()
    assert {k: v for k, v in document.items() if k != "poses"} == {k: v for k, v in committed.items() if k != "poses"}
    assert [p["id"] for p in document["poses"]] == [p["id"] for p in committed["poses"]]
    for ours, theirs in zip(document["poses"], committed["poses"], strict=True):
        assert (ours["group"], ours["active"], ours["instruction"]) == (theirs["group"], theirs["active"], theirs["instruction"])
    flat = np.abs(
        np.concatenate(
            [
                np.deg2rad(np.subtract(ours[key], theirs[key]))
                for ours, theirs in zip(document["poses"], committed["poses"], strict=True)
                for key in ("robot_q_deg", "human_deg")
            ]
        )
    )
    assert flat.size == 24 * (16 + 20)
    assert flat.max() <= ROUNDING_RAD + 1e-9, flat.max()
    assert np.count_nonzero(flat > 1e-6) <= 8, np.count_nonzero(flat > 1e-6)


def test_the_allegro_design_numbers_come_from_its_urdf_and_design_file(designed: DesignedLibrary) -> None:
    parameters = designed.parameters
    assert parameters.source.endswith("allegro_right.design.yml")
    assert parameters.tip_radius_m == {"index": 0.012, "middle": 0.012, "ring": 0.012, "thumb": 0.012}  # URDF spheres
    assert parameters.touch_m("thumb", "ring") == 0.024  # the old tool's constants, exactly
    assert parameters.palm_x_m("index") == 0.0111 + 0.012 + 0.006
    assert parameters.link_clearance_m("thumb", "index") == 0.022
    np.testing.assert_allclose(parameters.palm.lower, [-0.0297, -0.0565, -0.095], atol=1e-15)  # the palm's collision box
    np.testing.assert_allclose(parameters.palm.upper, [0.0111, 0.0565, 0.0], atol=1e-15)
    assert parameters.chains["index"] == ("joint_2.0", "joint_3.0") and parameters.chains["thumb"] == ("joint_14.0", "joint_15.0")
    assert parameters.spreading == ("index", "ring")
    np.testing.assert_array_equal(parameters.joint_poses_rad["flat"]["thumb"], np.deg2rad([16.8, 0, 0, 0]))


def test_without_a_design_file_the_numbers_are_fractions_of_the_hand(tmp_path: Path) -> None:
    """A copy of the Allegro (not the built-in files, so no design file): every value derived, close to the hand-tuned ones."""
    hand = RobotHand.from_files(*rescaled_allegro(tmp_path, 1.0, "allegro_copy"))
    derived, tuned = design_parameters(hand), design_parameters(RobotHand.load("allegro_right"))
    assert derived.source == "derived" and derived.tip_radius_m == tuned.tip_radius_m
    roles = joint_roles(hand)
    assert roles.flexion["index"] == (1, 2, 3) and roles.spread["index"] == (0,) and roles.spread["ring"] == (8,)
    np.testing.assert_array_equal(roles.sign[:12], np.ones(12))  # flexion toward the palm, spread toward the thumb: positive
    for finger, relaxed in derived.relaxed_rad.items():
        np.testing.assert_allclose(relaxed, tuned.relaxed_rad[finger], atol=np.deg2rad(3.0))
    for pose, fingers in tuned.joint_poses_rad.items():
        for finger, angles in fingers.items():
            np.testing.assert_allclose(
                derived.joint_poses_rad[pose][finger], angles, atol=np.deg2rad(6.0), err_msg=f"{pose} {finger}"
            )
    for pose, target in tuned.thumb_targets_m.items():
        np.testing.assert_allclose(derived.thumb_targets_m[pose], target, atol=0.002)
    lower, upper = hand.lower_rad + 0.03 - 1e-12, hand.upper_rad - 0.03 + 1e-12
    for fingers in derived.joint_poses_rad.values():
        for finger, angles in fingers.items():
            joints = hand.fingers[finger]
            assert (angles >= lower[joints]).all() and (angles <= upper[joints]).all()  # 0.03 rad inside the limits


def test_a_finger_with_fewer_than_three_poses_is_named(tmp_path: Path) -> None:
    urdf, description_path = three_fingered_allegro(tmp_path)
    raw = yaml.safe_load(description_path.read_text())
    raw["keypoints"]["thumb_tip"].pop("finger")  # no thumb tip: no pinches, grasps or thumb poses
    hand = RobotHand(HandDescription.from_dict(raw, base_dir=tmp_path, urdf_path=urdf))
    parameters = design_parameters(hand)
    no_middle = {pose: {f: v for f, v in spec.items() if f != "middle"} for pose, spec in parameters.joint_poses_rad.items()}
    designed = design_library(hand, parameters=parameters)
    assert designed.left_out[0].startswith("pinch_index_*") and "thumb poses: 'tri' has no thumb tip" in designed.left_out
    with pytest.raises(
        HandDescriptionError, match=r"finger middle of 'tri' gets 0 labelled calibration poses \(none\); its GP needs"
    ):
        design_library(hand, parameters=dataclasses.replace(parameters, joint_poses_rad=no_middle))


def test_bad_design_files_are_named(tmp_path: Path, allegro: RobotHand) -> None:
    cases = {
        "schema: 1\nfingertips: 3\n": "unknown keys \\['fingertips'\\]",
        "schema: 1\nhand: shadow\n": "is for hand 'shadow', not 'allegro_right'",
        "schema: 1\nrelaxed_deg: {pinky: [0, 0, 0, 0]}\n": "names finger 'pinky', which 'allegro_right' lacks",
        "schema: 1\nrelaxed_deg: {index: [0, 0]}\n": "finger index has 4 joints",
        "schema: 1\njoint_poses_deg: {wave: {}}\n": "joint_poses_deg must map some of flat, fist",
        "hello": "expected a mapping with schema: 1",
        "schema: 1\ntip_radius_m: {pinky: 0.01}\n": "tip_radius_m must be a radius",
        "schema: 1\nrelaxed_deg: {index: [0, a, 0, 0]}\n": "a value is not a number",
    }
    for k, (text, message) in enumerate(cases.items()):
        path = tmp_path / f"bad{k}.design.yml"
        path.write_text(text)
        with pytest.raises(HandDescriptionError, match=message):
            design_parameters(allegro, path)
    tuned = tmp_path / "tuned.design.yml"
    tuned.write_text("schema: 1\ntip_radius_m: 0.015\nthumb_targets_m: {thumb_up: [0.1, 0.0, 0.0]}\n")
    parameters = design_parameters(allegro, tuned)
    assert parameters.touch_m("thumb", "index") == 0.03 and parameters.source == str(tuned)
    np.testing.assert_array_equal(parameters.thumb_targets_m["thumb_up"], [0.1, 0.0, 0.0])
    np.testing.assert_allclose(parameters.relaxed_rad["index"], np.deg2rad([0, 15, 15, 10]), atol=np.deg2rad(3))  # derived


def test_pose_libraries_are_read_from_files(tmp_path: Path, designed: DesignedLibrary, allegro: RobotHand) -> None:
    path = write_library(designed, tmp_path / "mine.yaml")
    library, shipped = load_pose_library(path, hand=allegro), load_pose_library("allegro_right_v2", hand=allegro)
    assert library.id == "allegro_right_v2" and [p.id for p in library.poses] == [p.id for p in shipped.poses]
    assert library.digest != shipped.digest  # another file (its header differs)
    for ours, theirs in zip(library.poses, shipped.poses, strict=True):
        np.testing.assert_allclose(ours.robot_q_rad, theirs.robot_q_rad, atol=ROUNDING_RAD + 1e-9)
    with pytest.raises(HandDescriptionError, match="pose library file .*missing.yaml does not exist"):
        load_pose_library(tmp_path / "missing.yaml")
    (tmp_path / "other.yaml").write_text("method: hkvm\n")
    with pytest.raises(HandDescriptionError, match="other.yaml is not a pose library file .*respilot calibration-poses"):
        load_pose_library(tmp_path / "other.yaml")
    known = "known: allegro_left_v2, allegro_right_v2, or a .yaml file"
    with pytest.raises(UnknownNameError, match=f"unknown pose library 'allegro_v9'; {known}"):
        load_pose_library("allegro_v9")
