"""Bad input, as a new user gives it: every case is a clear error naming the file, frame or option and what to
do, or a documented safe behaviour. docs/bad_input.md lists them; each row there names its test here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.cli import main
from respilot.hands.human import HumanHand
from respilot.pipeline import load_command_recording

from .conftest import random_rotation

DOC = Path(__file__).parents[1] / "docs" / "bad_input.md"


@pytest.fixture(scope="module")
def session() -> dict[str, np.ndarray]:
    t, angles = benchmark_trajectory(160, seed=4)  # 1.6 s at 100 Hz
    return {"t": t, "glove_angles": angles, "keypoints": HumanHand().keypoints(angles)}


@pytest.fixture(scope="module")
def calibration_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("calibration") / "op.json"
    assert main(["calibrate", "--synthetic", "--out", str(path), "--quiet"]) == 0
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def save(tmp_path: Path, name: str = "s.npz", **arrays: np.ndarray) -> Path:
    path = tmp_path / name
    np.savez(path, **arrays)
    return path


# ------------------------------------------------------------------------------------------ teleop: time
def test_teleop_time_that_goes_backwards(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"][::-1].copy(), glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz")
    assert code == 2 and "t must increase" in err and "frame 1" in err and str(path) in err
    assert not (tmp_path / "c.npz").exists()


def test_teleop_time_that_jumps_back(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    t = session["t"].copy()
    t[80:] -= 0.5  # a clock reset in the middle
    path = save(tmp_path, t=t, glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz")
    assert code == 2 and "t must increase" in err and "frame 80" in err


def test_teleop_time_in_milliseconds(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"] * 1e3, glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz")
    assert code == 2 and "seconds" in err and "milliseconds" in err


# --------------------------------------------------------------------------------------- teleop: toggles
def test_a_toggle_after_the_recording(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"] + 100.0, glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--toggle", "10:index")
    assert code == 2 and "10 s is after the recording ends" in err and "from the recording's first frame" in err


def test_a_negative_toggle_time(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"], glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--toggle", "-1:index")
    assert code == 2 and "toggle times count from the recording's first frame and cannot be negative" in err


def test_toggle_times_count_from_the_first_frame(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"] + 100.0, glove_angles=session["glove_angles"])
    code, out, _ = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--toggle", "0.5:index", "1.0:index")
    assert code == 0 and "2 toggles" in out


def test_keys_without_realtime(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"], glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--keys")
    assert code == 2 and "--keys needs --realtime" in err


def test_scripted_toggles_with_keys_are_both_used(session: dict[str, np.ndarray]) -> None:
    from respilot.io.toggles import ScriptedToggles, ToggleEvent
    from respilot.pipeline.loop import LoopRunner

    scripted, other = ScriptedToggles([(0.1, "index")]), ScriptedToggles([(0.2, "ring")])
    from respilot.factory import build_pipeline, build_retargeter
    from respilot.frames import HandFrame
    from respilot.hands.robot import RobotHand
    from respilot.pipeline import Controller, InlineWorker, InMemorySink, RecordedFrames

    hand = RobotHand.load("allegro_right")
    frames = [HandFrame(float(t), a) for t, a in zip(session["t"][:40], session["glove_angles"][:40], strict=True)]
    worker = InlineWorker(build_pipeline(build_retargeter("hkvm", hand)))
    stats = LoopRunner(Controller(hand), worker, RecordedFrames(frames), InMemorySink(), toggles=[scripted, other]).run(
        duration_s=0.35, realtime=False
    )
    applied = [e for r in stats.results for e in r.toggles]
    assert applied == [ToggleEvent(0.1, "index", "scripted"), ToggleEvent(0.2, "ring", "scripted")]


# --------------------------------------------------------------------------------------- camera mistakes
def test_image_normalised_landmarks(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    points = session["keypoints"] - session["keypoints"][:, :1]  # MediaPipe's image landmarks: wrist z = 0 ...
    image = points[..., [1, 2, 0]] * [1.0, 1.0, 0.6] + [0.5, 0.6, 0.0]  # ... x, y fractions of the image
    image[..., 2] -= image[:, :1, 2]
    path = save(tmp_path, keypoints=image)
    code, _, err = run(capsys, "retarget", path, "--out", tmp_path / "r.npz")
    assert code == 2 and "image-normalised" in err and "world landmarks" in err


def test_a_left_hand_given_as_a_right_one(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    left = session["keypoints"] * [-1.0, 1.0, 1.0]  # a mirror image: a left hand
    path = save(tmp_path, keypoints=left)
    code, _, err = run(capsys, "retarget", path, "--out", tmp_path / "r.npz")
    assert code == 2 and "left hand" in err and "--side left" in err
    assert run(capsys, "retarget", path, "--out", tmp_path / "r.npz", "--side", "left")[0] == 0
    code, _, err = run(
        capsys,
        "retarget",
        save(tmp_path, "right.npz", keypoints=session["keypoints"]),
        "--out",
        tmp_path / "x.npz",
        "--side",
        "left",
    )
    assert code == 2 and "right hand" in err and "--side right" in err


def test_teleop_takes_a_side(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"], keypoints=session["keypoints"] * [-1.0, 1.0, 1.0])
    assert run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--side", "left")[0] == 0


# ------------------------------------------------------------------------------------------------ files
def test_a_npy_array_of_keypoints_is_read(tmp_path: Path, session: dict[str, np.ndarray], capsys, rng) -> None:
    keypoints = np.stack([k @ random_rotation(rng).T for k in session["keypoints"]])
    path = tmp_path / "k.npy"
    np.save(path, keypoints)
    code, out, _ = run(capsys, "retarget", path, "--out", tmp_path / "r.npz")
    assert code == 0 and "160 frames" in out
    assert np.load(tmp_path / "r.npz")["q"].shape == (160, 16)


def test_a_npy_array_of_the_wrong_shape(tmp_path: Path, capsys) -> None:
    path = tmp_path / "x.npy"
    np.save(path, np.zeros((10, 7)))
    code, _, err = run(capsys, "retarget", path, "--out", tmp_path / "r.npz")
    assert code == 2 and str(path) in err and "(T, 21, 3)" in err


def test_a_json_file_as_a_recording(tmp_path: Path, capsys) -> None:
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"keypoints": [[0, 0, 0]]}))
    code, _, err = run(capsys, "retarget", path, "--out", tmp_path / "r.npz")
    assert code == 2 and "JSON" in err and ".npz" in err and "unsafe" not in err and "pickle" not in err


def test_a_npy_file_as_a_calibration_recording(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = tmp_path / "c.npy"
    np.save(path, session["glove_angles"][:24])
    code, _, err = run(capsys, "calibrate", "--recording", path, "--out", tmp_path / "op.json")
    assert code == 2 and "pose_ids" in err and ".npz" in err and str(path) in err


def test_one_nan_frame_in_teleop(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    angles = session["glove_angles"].copy()
    angles[57, 5] = np.nan
    path = save(tmp_path, t=session["t"], glove_angles=angles)
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz")
    assert code == 2 and str(path) in err and "frame 57" in err and "--on-bad-frame hold" in err
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--on-bad-frame", "hold")
    assert code == 0 and "1 bad frames skipped" in err


def test_retarget_names_on_bad_frame_hold(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    angles = session["glove_angles"].copy()
    angles[3, 0] = np.inf
    code, _, err = run(capsys, "retarget", save(tmp_path, glove_angles=angles), "--out", tmp_path / "r.npz")
    assert code == 2 and "frame 3" in err and "--on-bad-frame hold" in err


# ------------------------------------------------------------------------------------------ options
def test_a_calibration_for_a_method_that_uses_none(
    tmp_path: Path, session: dict[str, np.ndarray], calibration_file: Path, capsys
) -> None:
    path = save(tmp_path, glove_angles=session["glove_angles"])
    code, _, err = run(
        capsys, "retarget", path, "--out", tmp_path / "r.npz", "--method", "hkvm", "--calibration", calibration_file
    )
    assert code == 2 and "'hkvm' does not use an operator calibration" in err


def test_calibrating_on_some_poses_warns(tmp_path: Path, capsys) -> None:
    from respilot.calibration.operator import SyntheticOperator
    from respilot.calibration.poses import load_pose_library

    samples = SyntheticOperator().calibrate(load_pose_library())
    keep = [s for s in samples if s.pose_id not in ("spread", "claw", "hook", "tripod", "quadpod", "thumb_up")]
    keep.append(keep[0])  # and one pose twice
    path = save(
        tmp_path,
        pose_ids=np.array([s.pose_id for s in keep]),
        glove_angles=np.stack([s.glove_angles_rad for s in keep]),
    )
    code, _, err = run(capsys, "calibrate", "--recording", path, "--out", tmp_path / "op.json", "--quiet")
    assert code == 0
    assert "calibrated on 18 of the library's 24 poses" in err and "missing: tripod, quadpod, thumb_up, spread, claw, hook" in err
    assert "pose pinch_index_near was recorded 2 times" in err


def test_a_distance_no_finger_can_reach(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"], glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "teleop", "--recording", path, "--out", tmp_path / "c.npz", "--distance", "0.5")
    assert code == 2 and "--distance 0.5" in err and "at most" in err


def test_calibration_sheet_writes_where_it_says(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    from respilot.cli import build_parser

    help_text = build_parser()._subparsers._group_actions[0].choices["calibration-sheet"].format_help()  # type: ignore[union-attr]
    assert "calibration_poses.png" in help_text and "default" in help_text
    assert run(capsys, "calibration-sheet")[0] == 0
    assert [p.name for p in tmp_path.iterdir()] == ["calibration_poses.png"]  # no ./docs/ folder made


# --------------------------------------------------------------------------------------- the outputs
def test_the_command_recording_keeps_the_recordings_times(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, t=session["t"] + 100.0, glove_angles=session["glove_angles"])
    out = tmp_path / "c.npz"
    assert run(capsys, "teleop", "--recording", path, "--out", out, "--toggle", "0.5:index")[0] == 0
    recorded = load_command_recording(out)
    assert recorded.t[0] == pytest.approx(100.0) and recorded.t[-1] == pytest.approx(100.0 + 1.59 + 1 / 300, abs=1e-9)
    assert recorded.q_c.shape == recorded.q.shape and recorded.constrained_fingers == ("index", "middle", "ring")
    on = recorded.constrained[:, 0]
    assert not on[recorded.t < 100.49].any() and on[recorded.t > 100.52].all()


def test_the_bad_input_table_names_real_tests() -> None:
    import re

    text = DOC.read_text()
    named = set(re.findall(r"`(test_[a-z0-9_]+)`", text))
    here = {name for name in globals() if name.startswith("test_")}
    assert named and named <= here | _other_test_names(), sorted(named - here - _other_test_names())
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`test_" in line]
    assert len(rows) >= 25


def _other_test_names() -> set[str]:
    import re

    names = set()
    for path in Path(__file__).parent.glob("test_*.py"):
        names |= set(re.findall(r"^def (test_[a-z0-9_]+)", path.read_text(), flags=re.M))
    return names


# ---------------------------------------------------------------------------------- camera-only calibration
def test_a_camera_only_operator_calibrates(tmp_path: Path, capsys, rng) -> None:
    from respilot.calibration.file import load_calibration
    from respilot.calibration.operator import SyntheticOperator
    from respilot.calibration.poses import load_pose_library

    samples = SyntheticOperator(seed=2).calibrate(load_pose_library())
    ids = np.array([s.pose_id for s in samples])
    camera = np.stack([s.keypoints_palm_m @ random_rotation(rng).T + rng.normal(size=3) for s in samples])  # type: ignore[operator]
    with_angles = save(
        tmp_path, "glove.npz", pose_ids=ids, glove_angles=np.stack([s.glove_angles_rad for s in samples]), keypoints=camera
    )
    camera_only = save(tmp_path, "camera.npz", pose_ids=ids, keypoints=camera)
    for path, out in ((with_angles, "glove.json"), (camera_only, "camera.json")):
        assert run(capsys, "calibrate", "--recording", path, "--out", tmp_path / out, "--quiet")[0] == 0
    glove, cam = load_calibration(tmp_path / "glove.json"), load_calibration(tmp_path / "camera.json")
    for finger, model in glove.residual.models.items():  # the inverse hand model gives the operator's own angles
        np.testing.assert_allclose(cam.residual.models[finger].inputs_rad, model.inputs_rad, atol=1e-9)
        np.testing.assert_allclose(cam.residual.models[finger].targets, model.targets, atol=1e-6)
    mirrored = save(tmp_path, "left.npz", pose_ids=ids, keypoints=camera * [-1.0, 1.0, 1.0])
    code, _, err = run(capsys, "calibrate", "--recording", mirrored, "--out", tmp_path / "x.json", "--quiet")
    assert code == 2 and "--side left" in err


# ------------------------------------------------------------------------------------------- evaluate
def test_evaluate_a_recording_without_its_calibration(tmp_path: Path, session: dict[str, np.ndarray], capsys) -> None:
    path = save(tmp_path, glove_angles=session["glove_angles"])
    code, _, err = run(capsys, "evaluate", "workspace", "--recording", path, "--out", tmp_path / "e")
    assert code == 2 and "give one --calibration per --recording (got 1 recordings, 0 calibrations)" in err


def test_evaluate_a_recording_too_short_for_a_workspace(
    tmp_path: Path, session: dict[str, np.ndarray], calibration_file: Path, capsys
) -> None:
    path = save(tmp_path, glove_angles=session["glove_angles"][:50])
    argv = (
        "evaluate",
        "workspace",
        "--recording",
        path,
        "--calibration",
        calibration_file,
        "--out",
        tmp_path / "e",
        "--methods",
        "hkvm",
    )
    code, _, err = run(capsys, *argv)
    assert code == 2 and "only 50 usable frames of 50" in err and "at least 100" in err


def test_a_live_frame_of_image_landmarks_is_refused() -> None:
    from respilot.errors import InvalidInputError
    from respilot.frames import HandFrame

    points = HumanHand().keypoints(np.zeros(20))[:, [1, 2, 0]] + [0.5, 0.4, 0.0]  # x, y in the image, wrist z = 0
    with pytest.raises(InvalidInputError, match="HandFrame.from_keypoints: .* image-normalised landmarks"):
        HandFrame.from_keypoints(points)
    HandFrame.from_keypoints(points + [0.0, 0.0, 0.3])  # the same hand in metres, 30 cm from a camera: fine
