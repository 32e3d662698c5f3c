"""The respilot command: offline retargeting, presets, calibration settings, teleop and the benchmark, end to end."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import msgspec
import numpy as np
import pytest

from respilot import __version__
from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.file import load_calibration
from respilot.cli import main
from respilot.config import load_config, preset_names
from respilot.hands.human import HumanHand
from respilot.io.recording import load_recording
from respilot.pipeline import load_command_recording
from respilot.retarget.hkvm import HKVMRetargeter

from .conftest import random_rotation


@pytest.fixture
def recording(tmp_path: Path, human: HumanHand, rng: np.random.Generator) -> tuple[Path, np.ndarray, np.ndarray]:
    t, angles = benchmark_trajectory(250, seed=3)
    canonical = human.keypoints(angles)
    # as a camera would see them: every frame in its own pose in the camera frame
    keypoints = np.stack([c @ random_rotation(rng).T + rng.normal(size=3) for c in canonical])
    path = tmp_path / "session.npz"
    np.savez(path, keypoints=keypoints, glove_angles=angles, t=t)
    return path, angles, t


def test_retarget_keypoints_in_any_frame(tmp_path: Path, recording: tuple[Path, np.ndarray, np.ndarray], allegro, capsys) -> None:
    path, angles, t = recording
    out = tmp_path / "robot.npz"
    assert main(["retarget", str(path), "--out", str(out), "--no-progress"]) == 0
    result = np.load(out)
    assert result["q"].shape == (250, 16)
    assert tuple(result["joint_names"]) == allegro.joint_names
    assert set(result["status"]) <= {"converged", "max_evals", "timeout", "roundoff_limited"}
    assert result["cost"].shape == result["time_ms"].shape == (250,)
    np.testing.assert_allclose(result["t"], t)
    q = result["q"]
    assert np.isfinite(q).all() and (q >= allegro.lower_rad).all() and (q <= allegro.upper_rad).all()
    assert "retargeted 250 frames with hkvm" in capsys.readouterr().out
    # The same motion given as glove angles only gives the same robot motion (human model keypoints).
    angles_only = tmp_path / "angles.npz"
    np.savez(angles_only, glove_angles=angles)
    out_2 = tmp_path / "robot_2.npz"
    assert main(["retarget", str(angles_only), "--out", str(out_2), "--no-progress", "--method", "hkvm"]) == 0
    np.testing.assert_allclose(np.load(out_2)["q"], q, atol=1e-6)


def test_progress_bar_on_long_inputs(tmp_path: Path, recording: tuple[Path, np.ndarray, np.ndarray], capsys) -> None:
    path, _, _ = recording
    assert main(["retarget", str(path), "--out", str(tmp_path / "o.npz")]) == 0
    err = capsys.readouterr().err
    assert "retarget hkvm [" in err and "250/250" in err


def test_bad_inputs_give_one_clear_line(tmp_path: Path, human: HumanHand, capsys) -> None:
    out = tmp_path / "o.npz"
    cases = []
    np.savez(tmp_path / "empty.npz", something=np.zeros(3))
    cases.append(("empty.npz", "has neither 'keypoints' nor 'glove_angles'"))
    np.savez(tmp_path / "shape.npz", keypoints=np.zeros((5, 20, 3)))
    cases.append(("shape.npz", r"keypoints must have shape \(T, 21, 3\)"))
    angles = np.zeros((5, 20))
    angles[3, 7] = np.nan
    np.savez(tmp_path / "nan.npz", glove_angles=angles)
    cases.append(("nan.npz", "frame 3: glove angle index_dip_flex is nan"))
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    cases.append(("junk.npz", "is not a readable recording"))
    cases.append(("missing.npz", "does not exist"))
    np.savez(tmp_path / "lengths.npz", glove_angles=np.zeros((5, 20)), keypoints=np.zeros((4, 21, 3)))
    cases.append(("lengths.npz", "different lengths"))
    for name, message in cases:
        assert main(["retarget", str(tmp_path / name), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("respilot retarget: error:")
        assert re.search(message, err), (name, err)
        assert not out.exists()
    # an unknown method is refused by the argument parser, with the choices
    with pytest.raises(SystemExit) as exit_info:
        main(["retarget", str(tmp_path / "nan.npz"), "--out", str(out), "--method", "nonsense"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "argument --method: invalid choice: 'nonsense'" in err and re.search(r"choose from .*resgp", err)
    assert not out.exists()


def test_bad_frames_can_be_held(tmp_path: Path) -> None:
    angles = np.tile(np.deg2rad(np.r_[10, 5, 20, 10, np.tile([0, 30, 30, 20], 4)]), (6, 1))
    angles[3, 7] = np.nan
    np.savez(tmp_path / "nan.npz", glove_angles=angles)
    out = tmp_path / "o.npz"
    assert main(["retarget", str(tmp_path / "nan.npz"), "--out", str(out), "--on-bad-frame", "hold"]) == 0
    result = np.load(out)
    assert list(result["status"]).count("held") == 1 and result["status"][3] == "held"
    np.testing.assert_array_equal(result["q"][3], result["q"][2])


def test_bench_writes_the_json_shape(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert main(["bench", "--frames", "150", "--json", str(out), "--only", "hkvm"]) == 0
    report = json.loads(out.read_text())
    assert set(report) == {"machine", "trajectory", "results"} and list(report["results"]) == ["hkvm"]
    assert {"cpu", "cores", "python", "pin", "nlopt"} <= set(report["machine"])
    assert report["trajectory"] == {"n_frames": 150, "seed": 0, "rate_hz": 100.0, "hand": "allegro_right"}
    hkvm = report["results"]["hkvm"]
    for key in ("median_ms", "p99_ms", "max_ms", "mean_ms", "evals_median", "excess_cost_median", "excess_cost_max"):
        assert np.isfinite(hkvm[key]), key
    assert hkvm["n"] == 150 and sum(hkvm["statuses"].values()) == 150
    assert set(hkvm["statuses"]) <= {"converged", "roundoff_limited", "max_evals", "timeout"}
    assert hkvm["solver"] == "newton" and 1 <= hkvm["evals_median"] <= 30  # the preset's Newton evaluation cap
    # every frame reaches the reference solver's cost from the same warm start
    assert abs(hkvm["excess_cost_median"]) < 1e-9 and hkvm["excess_cost_max"] < 1e-8
    assert hkvm["cost_median"] > 0
    assert "hkvm" in capsys.readouterr().out


def test_the_console_script_runs_the_command() -> None:
    (entry,) = [e for e in metadata.entry_points(group="console_scripts") if e.name == "respilot"]
    assert entry.value == "respilot.cli:main" and entry.load() is main
    script = Path(sys.executable).with_name("respilot")
    if not script.exists():
        pytest.skip(f"the console script is not installed beside {sys.executable}")
    done = subprocess.run([str(script), "--help"], capture_output=True, text=True, check=True)
    for command in ("bench", "retarget", "calibrate", "calibration-sheet", "teleop", "evaluate", "demo", "hands", "presets"):
        assert command in done.stdout, command
    done = subprocess.run([str(script), "hands"], capture_output=True, text=True, check=True)
    assert done.stdout.startswith("allegro_right: 16 joints")
    done = subprocess.run([str(script), "--version"], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == f"respilot {__version__}"


def test_python_dash_m_runs_the_command() -> None:
    done = subprocess.run([sys.executable, "-m", "respilot.cli", "hands"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("allegro_right: 16 joints")


def test_presets_lists_every_shipped_preset(capsys) -> None:
    assert main(["presets"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(":")[0] for line in lines] == list(preset_names())
    for line in ("hkvm: method hkvm, hand any", "resgp_paper: method resgp, hand any", "joint: method joint, hand any"):
        assert line in lines


def test_retarget_with_a_preset_file(tmp_path: Path, recording: tuple[Path, np.ndarray, np.ndarray], allegro, capsys) -> None:
    path, _, _ = recording
    preset = tmp_path / "stiff.yaml"
    preset.write_text("method: hkvm\ngamma: 0.05\n")  # twenty times the preset's pull toward the open hand
    out, default = tmp_path / "stiff.npz", tmp_path / "default.npz"
    assert main(["retarget", str(path), "--out", str(out), "--no-progress", "--preset", str(preset)]) == 0
    assert main(["retarget", str(path), "--out", str(default), "--no-progress"]) == 0
    q = np.load(out)["q"]
    # the same as the library's HKVM with those settings on the same frames
    retargeter = HKVMRetargeter(allegro, load_config(preset))
    frames = load_recording(path).completed(retargeter.human_hand, derive_angles=False)
    expected = np.stack([retargeter.retarget(frames.frame(i)).q for i in range(len(frames))])
    np.testing.assert_allclose(q, expected, rtol=0, atol=1e-12)
    assert np.abs(q - np.load(default)["q"]).max() > 0.05  # and not the shipped preset's
    # the larger gamma keeps the hand more open
    assert np.abs(q).sum(axis=1).mean() < np.abs(np.load(default)["q"]).sum(axis=1).mean()
    capsys.readouterr()

    bad = tmp_path / "bad.yaml"
    bad.write_text("method: hkvm\nnewton: {max_evals: 0}\n")
    left = tmp_path / "left.yaml"
    left.write_text("method: hkvm\nhand: allegro_left\n")
    for preset_argument, message in (
        ("ik", "preset ik is for method 'ik', not 'hkvm'"),
        ("nosuch", "unknown preset 'nosuch'; known: dexpilot, gp, hkvm"),
        (str(bad), f"{bad}: Expected `int` >= 1 - at newton.max_evals"),
        (str(left), "the hkvm settings are for hand 'allegro_left', not 'allegro_right'"),
        (str(tmp_path / "missing.yaml"), "does not exist"),
    ):
        failed = tmp_path / "failed.npz"
        assert main(["retarget", str(path), "--out", str(failed), "--preset", preset_argument]) == 2
        err = capsys.readouterr().err
        assert err.startswith("respilot retarget: error:") and message in err, (preset_argument, err)
        assert not failed.exists()


def test_calibrate_takes_a_preset_and_overrides_its_fitter_and_seed(tmp_path: Path, capsys) -> None:
    out = tmp_path / "paper.json"
    argv = ["calibrate", "--synthetic", "--out", str(out), "--quiet"]
    assert main([*argv, "--preset", "resgp_paper", "--fitter", "lbfgs", "--seed", "3"]) == 0
    assert "calibrated synthetic-0 on 24 poses" in capsys.readouterr().out
    paper = load_config("resgp_paper")
    settings = load_calibration(out).settings
    # the paper's base, labelling and unbounded fit, with the fitter and seed from the command line
    assert settings == msgspec.structs.replace(paper, gp=msgspec.structs.replace(paper.gp, fitter="lbfgs", seed=3))
    assert {m.fitter for m in load_calibration(out).residual.models.values()} == {"lbfgs"}
    assert main([*argv, "--preset", "hkvm"]) == 2
    assert "these settings are for method 'hkvm', not 'resgp'" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--fitter", "sgd"])
    assert exit_info.value.code == 2 and "invalid choice: 'sgd'" in capsys.readouterr().err


def test_teleop_with_a_preset_reports_frames_and_drops(tmp_path: Path, allegro, capsys) -> None:
    t, angles = benchmark_trajectory(40, seed=2)
    session, out = tmp_path / "session.npz", tmp_path / "commands.npz"
    np.savez(session, glove_angles=angles, t=t)
    argv = ["teleop", "--recording", str(session), "--out", str(out), "--method", "hkvm", "--preset", "hkvm"]
    assert main(argv) == 0
    ticks = round((t[-1] - t[0] + 2.0 / 300.0) * 300.0)  # the recording's span and a tick for the last frame
    assert f"hkvm: 40 frames (0 dropped), {ticks} control ticks at 300 Hz" in capsys.readouterr().out
    commands = load_command_recording(out)
    assert commands.q.shape == (ticks, 16) and commands.joint_names == allegro.joint_names
    assert (commands.q >= allegro.lower_rad).all() and (commands.q <= allegro.upper_rad).all()
    with pytest.raises(SystemExit) as exit_info:
        main([*argv[:-4], "--method", "resgpp"])
    assert exit_info.value.code == 2 and "invalid choice: 'resgpp'" in capsys.readouterr().err
