"""Calibration: the pose library, synthetic operators, datasets, Res-GP / GP and the calibration file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from respilot.calibration.dataset import build_datasets
from respilot.calibration.file import load_calibration, save_calibration
from respilot.calibration.fit import calibrate
from respilot.calibration.labels import base_labels
from respilot.calibration.model import Calibration
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.calibration.recording import make_samples
from respilot.cli import main
from respilot.errors import CalibrationError, InvalidInputError, MissingInputError, UnknownNameError
from respilot.factory import build_retargeter
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.gp.representation import rows_from_angles
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter
from respilot.retarget.hkvm import HKVMRetargeter
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter

FINGERS = ("thumb", "index", "middle", "ring")


def resgp(hand: RobotHand, calibration: Calibration) -> Retargeter:
    return build_retargeter("resgp", hand, calibration=calibration)


def gp(hand: RobotHand, calibration: Calibration) -> Retargeter:
    return build_retargeter("gp", hand, calibration=calibration)


HUMAN_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def library(hand: RobotHand) -> PoseLibrary:
    return load_pose_library("allegro_right_v2", hand=hand)


@pytest.fixture(scope="module")
def operator() -> SyntheticOperator:
    return SyntheticOperator(name="test-op", hand_length_m=0.185, hand_breadth_m=0.083, seed=4)


@pytest.fixture(scope="module")
def calibration(hand: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> Calibration:
    return calibrate(operator.calibrate(library), hand, library, operator={"name": operator.name})


# ----------------------------------------------------------------------------------------- the poses
def test_the_library_has_the_papers_structure(library: PoseLibrary, hand: RobotHand) -> None:
    assert len(library) == 24 and library.hand == "allegro_right"
    ids = [p.id for p in library.poses]
    assert len(set(ids)) == 24
    for finger in ("index", "middle", "ring"):
        for where in ("near", "half", "far"):
            assert library.pose(f"pinch_{finger}_{where}").active_fingers == ("thumb", finger)
    for required in ("thumb_palm_base", "thumb_out", "fist", "flat", "spread"):
        assert required in ids
    for finger in FINGERS:
        assert len(library.poses_for(finger)) >= 3
    for pose in library.poses:
        hand.check_configuration(pose.robot_q_rad)
        assert (pose.human_angles_rad >= HUMAN_RANGE_RAD[:, 0] - 1e-9).all()
        assert (pose.human_angles_rad <= HUMAN_RANGE_RAD[:, 1] + 1e-9).all()
        assert pose.instruction and set(pose.active_fingers) <= set(FINGERS)
    with pytest.raises(UnknownNameError, match="unknown calibration pose 'wave'"):
        library.pose("wave")


@pytest.mark.parametrize("finger", ["index", "middle", "ring"])
def test_pinch_poses_pinch_near_halfway_and_far(library: PoseLibrary, hand: RobotHand, finger: str) -> None:
    from respilot.hands.human import HumanHand

    human = HumanHand(library.human_hand_length_m, library.human_hand_breadth_m)
    robot_centres, human_centres = [], []
    for where in ("near", "half", "far"):
        pose = library.pose(f"pinch_{finger}_{where}")
        tips = hand.keypoint_positions(pose.robot_q_rad)
        thumb, other = tips[hand.fingertips["thumb"]], tips[hand.fingertips[finger]]
        assert np.linalg.norm(thumb - other) == pytest.approx(0.024, abs=1e-3)  # two 12 mm spheres touching
        robot_centres.append((thumb + other) / 2)
        keypoints = human.keypoints(pose.human_angles_rad)
        assert np.linalg.norm(keypoints[4] - keypoints[HUMAN_TIPS[finger]]) == pytest.approx(0.012, abs=1e-3)
        human_centres.append((keypoints[4] + keypoints[HUMAN_TIPS[finger]]) / 2)
    for centres, origin in ((robot_centres, np.zeros(3)), (human_centres, human.keypoints(np.zeros(20))[9] / 2)):
        distance = [np.linalg.norm(c - origin) for c in centres]
        assert distance[0] < distance[1] < distance[2]
        assert np.linalg.norm(centres[1] - (centres[0] + centres[2]) / 2) < 0.01  # the halfway point


def test_thumb_poses_reach_the_palm_base_and_stay_clear_of_the_palm(library: PoseLibrary, hand: RobotHand) -> None:
    thumb = hand.fingertips["thumb"]
    base = hand.keypoint_positions(library.pose("thumb_palm_base").robot_q_rad)[thumb]
    out = hand.keypoint_positions(library.pose("thumb_out").robot_q_rad)[thumb]
    tips = [hand.keypoint_positions(p.robot_q_rad)[thumb] for p in library.poses if "thumb" in p.active_fingers]
    over_the_palm = [t for t in tips if abs(t[1]) < 0.0565]  # in front of the palm (half-width 56.5 mm)
    assert base[2] == min(t[2] for t in over_the_palm)  # the lowest: down toward the base of the palm
    assert base[0] < 0.04  # against the palm's front face (x = 0.011 m, tip radius 0.012 m)
    assert out[1] > 0.14 and out[0] < 0.04  # out to the side, not above the palm


# ----------------------------------------------------------------------------------------- operators
def test_synthetic_operators_are_personal_and_reproducible(library: PoseLibrary) -> None:
    a, b = SyntheticOperator(seed=1), SyntheticOperator(seed=2)
    first, again = a.calibrate(library), a.calibrate(library)
    np.testing.assert_array_equal(first[0].glove_angles_rad, again[0].glove_angles_rad)
    assert not np.array_equal(first[0].glove_angles_rad, b.calibrate(library)[0].glove_angles_rad)
    assert not np.array_equal(first[0].glove_angles_rad, a.calibrate(library, attempt=1)[0].glove_angles_rad)
    errors = np.concatenate([s.glove_angles_rad - p.human_angles_rad for s, p in zip(first, library.poses, strict=True)])
    assert 1.0 < np.rad2deg(np.median(np.abs(errors))) < 12.0  # a few degrees, as a person matching a picture
    for sample in first:
        np.testing.assert_allclose(sample.keypoints_palm_m, a.hand.keypoints(sample.glove_angles_rad))


# ------------------------------------------------------------------------------------------ datasets
def test_datasets_use_partial_labels_and_the_residual_definition(
    hand: RobotHand, library: PoseLibrary, operator: SyntheticOperator
) -> None:
    samples = operator.calibrate(library)
    base = base_labels(samples, HKVMRetargeter(hand)).q_rad
    datasets = build_datasets(samples, base, hand)
    for finger in FINGERS:
        data = datasets[finger]
        assert data.pose_ids == tuple(p.id for p in library.poses_for(finger))
        assert data.inputs_rad.shape == (len(data.pose_ids), 4) and data.residual_targets.shape == (len(data.pose_ids), 8)
    row = [s.pose_id for s in samples].index("pinch_index_far")
    joints = hand.fingers["index"]
    expected = rows_from_angles(samples[row].robot_q_rad[joints]) - rows_from_angles(base[row][joints])
    k = datasets["index"].pose_ids.index("pinch_index_far")
    np.testing.assert_allclose(datasets["index"].residual_targets[k], expected.reshape(-1))
    np.testing.assert_allclose(datasets["index"].inputs_rad[k], samples[row].glove_angles_rad[4:8])


# -------------------------------------------------------------------------------------- retargeters
def test_res_gp_and_gp_reproduce_the_calibration_labels(hand: RobotHand, calibration: Calibration) -> None:
    resgp_, gp_ = resgp(hand, calibration), gp(hand, calibration)
    worst_resgp, worst_gp = 0.0, 0.0
    for sample in calibration.samples:
        resgp_.reset()
        q_resgp, q_gp = resgp_.retarget(sample.frame()).q, gp_.retarget(sample.frame()).q
        for finger in sample.active_fingers:
            joints = hand.fingers[finger]
            worst_resgp = max(worst_resgp, float(np.abs(q_resgp[joints] - sample.robot_q_rad[joints]).max()))
            worst_gp = max(worst_gp, float(np.abs(q_gp[joints] - sample.robot_q_rad[joints]).max()))
    assert worst_resgp < 0.05, worst_resgp
    assert worst_gp < 0.05, worst_gp


def test_res_gp_moves_hkvm_toward_the_labels(hand: RobotHand, calibration: Calibration) -> None:
    resgp_, hkvm = resgp(hand, calibration), HKVMRetargeter(hand)
    sample = next(s for s in calibration.samples if s.pose_id == "thumb_palm_base")
    hkvm_error = np.abs(hkvm.retarget(sample.frame()).q[12:] - sample.robot_q_rad[12:]).max()
    resgp_error = np.abs(resgp_.retarget(sample.frame()).q[12:] - sample.robot_q_rad[12:]).max()
    assert hkvm_error > 0.2 and resgp_error < 0.05  # HKVM cannot reach the base of the palm; Res-GP can


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fractions=st.lists(st.floats(-0.2, 1.2), min_size=20, max_size=20))
def test_outputs_are_finite_and_within_limits(hand: RobotHand, calibration: Calibration, fractions: list[float]) -> None:
    angles = HUMAN_RANGE_RAD[:, 0] + np.array(fractions) * (HUMAN_RANGE_RAD[:, 1] - HUMAN_RANGE_RAD[:, 0])
    for retargeter in (resgp(hand, calibration), gp(hand, calibration)):
        q = retargeter.retarget(HandFrame(0.0, angles)).q
        assert np.isfinite(q).all() and (q >= hand.lower_rad).all() and (q <= hand.upper_rad).all()


def test_keypoint_only_frames_work_through_the_inverse_model(
    hand: RobotHand, calibration: Calibration, operator: SyntheticOperator
) -> None:
    sample = calibration.samples[5]
    with_angles = resgp(hand, calibration).retarget(sample.frame()).q
    keypoints_only = resgp(hand, calibration).retarget(HandFrame(0.0, keypoints_palm_m=sample.keypoints_palm_m)).q
    np.testing.assert_allclose(keypoints_only, with_angles, atol=1e-9)


# ------------------------------------------------------------------------------------------ the file
def test_the_file_alone_restores_an_identical_retargeter(tmp_path: Path, hand: RobotHand, calibration: Calibration) -> None:
    path = tmp_path / "operator.json"
    save_calibration(calibration, path)
    assert [p.name for p in tmp_path.iterdir()] == ["operator.json"]
    restored = load_calibration(path, hand=hand)
    assert restored.library_id == "allegro_right_v2" and restored.operator["name"] == "test-op"
    original, again = resgp(hand, calibration), resgp(hand, restored)
    rng = np.random.default_rng(0)
    for k in range(20):
        angles = np.clip(calibration.samples[k].glove_angles_rad + rng.normal(scale=0.05, size=20), *HUMAN_RANGE_RAD.T)
        frame = HandFrame(0.01 * k, angles)
        np.testing.assert_array_equal(original.retarget(frame).q, again.retarget(frame).q)
    save_calibration(restored, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_bytes() == path.read_bytes()  # the round trip is bit-identical
    direct_original, direct_again = gp(hand, calibration), gp(hand, restored)
    frame = calibration.samples[0].frame()
    np.testing.assert_array_equal(direct_original.retarget(frame).q, direct_again.retarget(frame).q)


def test_bad_calibration_files(tmp_path: Path, hand: RobotHand, calibration: Calibration) -> None:
    path = tmp_path / "operator.json"
    save_calibration(calibration, path)
    text = path.read_text()
    document = json.loads(text)

    def write(name: str, content: str) -> Path:
        target = tmp_path / name
        target.write_text(content)
        return target

    with pytest.raises(CalibrationError, match="truncated or corrupt"):
        load_calibration(write("truncated.json", text[: len(text) // 2]))
    tampered = dict(document, operator={"name": "someone else"})
    with pytest.raises(CalibrationError, match="checksum does not match"):
        load_calibration(write("tampered.json", json.dumps(tampered)))
    with pytest.raises(CalibrationError, match="schema 3, newer than this respilot"):
        load_calibration(write("newer.json", json.dumps(dict(document, schema=3))))
    with pytest.raises(CalibrationError, match="not a respilot calibration file"):
        load_calibration(write("other.json", json.dumps({"hello": 1})))
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "missing.json")
    other_robot = RobotHand(hand.description.__class__(**{**hand.description.__dict__, "name": "allegro_left"}))
    with pytest.raises(CalibrationError, match="is for robot hand 'allegro_right'.*not 'allegro_left'"):
        load_calibration(path, hand=other_robot)
    with pytest.raises(CalibrationError, match="not 'allegro_left'"):
        resgp(other_robot, calibration)


# ----------------------------------------------------------------------------------------- bad data
def test_bad_recorded_data(hand: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> None:
    samples = operator.calibrate(library)
    angles = np.stack([s.glove_angles_rad for s in samples])
    ids = [s.pose_id for s in samples]
    broken = angles.copy()
    broken[7, 3] = np.nan
    with pytest.raises(InvalidInputError, match="calibration pose pinch_ring_half: glove angle thumb_ip_flex is nan"):
        make_samples(library, ids, broken)
    with pytest.raises(UnknownNameError, match="unknown calibration pose 'jazz_hands'"):
        make_samples(library, ["jazz_hands", *ids[1:]], angles)
    few_ring = tuple(s for s in samples if "ring" not in s.active_fingers or s.pose_id in ("pinch_ring_near", "fist"))
    with pytest.raises(InvalidInputError, match="finger ring has 2 labelled calibration poses; its GP needs at least 3"):
        calibrate(few_ring, hand, library, operator={"name": "x"}, direct_gp=False)


def test_duplicate_poses_are_regularised(hand: RobotHand, library: PoseLibrary, operator: SyntheticOperator) -> None:
    samples = operator.calibrate(library)
    doubled = samples + samples[:6]  # the same matches twice: a singular kernel matrix without the noise floor
    calibrated = calibrate(doubled, hand, library, operator={"name": "x"}, direct_gp=False)
    assert all(np.isfinite(m.log_marginal_likelihood) for m in calibrated.residual.models.values())
    q = resgp(hand, calibrated).retarget(samples[0].frame()).q
    assert np.isfinite(q).all()


# ------------------------------------------------------------------------------------------ the CLI
def test_calibrate_and_retarget_from_the_command_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "op.json"
    assert main(["calibrate", "--synthetic", "--out", str(out), "--operator-seed", "3", "--hand-length", "0.18"]) == 0
    captured = capsys.readouterr()
    assert "pose 24/24" in captured.err and "fitting thumb" in captured.err
    assert "calibrated synthetic-3 on 24 poses" in captured.out
    calibration = load_calibration(out)
    assert calibration.operator["hand_length_m"] == 0.18 and calibration.operator["synthetic"]

    samples = calibration.samples
    recording = tmp_path / "recorded.npz"
    np.savez(
        recording, pose_ids=np.array([s.pose_id for s in samples]), glove_angles=np.stack([s.glove_angles_rad for s in samples])
    )
    recorded_out = tmp_path / "recorded.json"
    assert main(["calibrate", "--recording", str(recording), "--out", str(recorded_out), "--quiet"]) == 0
    assert load_calibration(recorded_out).operator["synthetic"] is False

    session = tmp_path / "session.npz"
    np.savez(session, glove_angles=np.stack([s.glove_angles_rad for s in samples]))
    for method in ("resgp", "gp"):
        result_path = tmp_path / f"{method}.npz"
        assert main(["retarget", str(session), "--out", str(result_path), "--method", method, "--calibration", str(out)]) == 0
        q = np.load(result_path)["q"]
        assert q.shape == (24, 16) and np.isfinite(q).all()
    assert main(["retarget", str(session), "--out", str(tmp_path / "x.npz"), "--method", "resgp"]) == 2
    assert "needs an operator calibration" in capsys.readouterr().err


def test_registry_loads_calibrations(tmp_path: Path, hand: RobotHand, calibration: Calibration) -> None:
    path = tmp_path / "c.json"
    save_calibration(calibration, path)
    assert isinstance(build_retargeter("resgp", hand, calibration=path), ResidualRetargeter)
    assert isinstance(build_retargeter("gp", hand, calibration=path), LearnedRetargeter)
    with pytest.raises(MissingInputError, match="'gp' needs an operator calibration"):
        build_retargeter("gp", hand)


def test_a_schema_1_file_is_read_as_it_was_made(tmp_path: Path, hand: RobotHand, calibration: Calibration) -> None:
    """respilot 0.1 files kept an HKVM preset and labelled each pose with one cold start from zero."""
    from respilot.calibration.file import _digest, calibration_to_json
    from respilot.config import HKVMConfig

    document = calibration_to_json(calibration)
    old_hkvm = {
        "method": "hkvm", "beta": 1.6, "gamma": 0.0025, "vectors": [list(v) for v in HKVMConfig().vectors],
        "solver": "newton", "time_budget_ms": 100.0, "cold_start_both_solvers": True,
        "newton": {"decrease_tol": 1e-10, "gradient_tol": 1e-9, "max_evals": 30},
        "slsqp": {"ftol_rel": 1e-6, "xtol_rel": 0.0, "max_evals": 200},
        "human_hand": {"length_m": 0.19, "breadth_m": 0.085},
    }  # fmt: skip
    old = {key: value for key, value in document.items() if key not in ("settings", "sha256")}
    old.update(schema=1, hkvm=old_hkvm, samples=[{k: v for k, v in s.items() if k != "base_q_rad"} for s in document["samples"]])
    old["sha256"] = _digest(old)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    restored = load_calibration(path, hand=hand)
    assert restored.settings.labels == "cold" and restored.settings.anchors is None
    assert restored.settings.base.cold_start.seeds == ("rest",) and restored.settings.base.cold_start.solvers == (
        "newton",
        "slsqp",
    )
    expected = base_labels(calibration.samples, HKVMRetargeter(hand, restored.settings.base), "cold").q_rad
    np.testing.assert_array_equal(restored.base_q_rad, expected)  # recomputed as schema 1 made them
    for finger, model in calibration.residual.models.items():
        np.testing.assert_array_equal(restored.residual.models[finger].targets, model.targets)
    q = resgp(hand, restored).retarget(calibration.samples[0].frame()).q
    assert np.isfinite(q).all()
