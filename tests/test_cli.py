"""The respilot command: offline retargeting and the benchmark, end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.cli import main
from respilot.hands.human import HumanHand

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
    cases.append(("junk.npz", "not a readable .npz"))
    cases.append(("missing.npz", "does not exist"))
    np.savez(tmp_path / "lengths.npz", glove_angles=np.zeros((5, 20)), keypoints=np.zeros((4, 21, 3)))
    cases.append(("lengths.npz", "different lengths"))
    for name, message in cases:
        assert main(["retarget", str(tmp_path / name), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("respilot retarget: error:")
        assert __import__("re").search(message, err), (name, err)
        assert not out.exists()
    assert main(["retarget", str(tmp_path / "nan.npz"), "--out", str(out), "--method", "nonsense"]) == 2
    assert "unknown retargeting method 'nonsense'" in capsys.readouterr().err


def test_bad_frames_can_be_held(tmp_path: Path) -> None:
    angles = np.tile(np.deg2rad(np.r_[10, 5, 20, 10, np.tile([0, 30, 30, 20], 4)]), (6, 1))
    angles[3, 7] = np.nan
    np.savez(tmp_path / "nan.npz", glove_angles=angles)
    out = tmp_path / "o.npz"
    assert main(["retarget", str(tmp_path / "nan.npz"), "--out", str(out), "--on-bad-frame", "hold"]) == 0
    result = np.load(out)
    assert list(result["status"]).count("held") == 1 and result["status"][3] == "held"
    np.testing.assert_array_equal(result["q"][3], result["q"][2])


def test_bench_writes_the_json_shape(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    assert main(["bench", "--frames", "150", "--json", str(out), "--only", "hkvm"]) == 0
    report = json.loads(out.read_text())
    assert set(report) >= {"machine", "results"}
    assert {"cpu", "cores", "python", "pin", "nlopt"} <= set(report["machine"])
    hkvm = report["results"]["hkvm"]
    for key in ("median_ms", "p99_ms", "max_ms", "n", "evals_median", "excess_cost_median", "excess_cost_max"):
        assert key in hkvm
    assert hkvm["n"] == 150
    assert 0 < hkvm["median_ms"] <= hkvm["p99_ms"] <= hkvm["max_ms"]
    assert abs(hkvm["excess_cost_median"]) < 1e-6


def test_console_script_and_help() -> None:
    done = subprocess.run([sys.executable, "-m", "respilot.cli", "--help"], capture_output=True, text=True, check=True)
    assert "retarget" in done.stdout and "bench" in done.stdout
    done = subprocess.run([sys.executable, "-m", "respilot.cli", "hands"], capture_output=True, text=True, check=True)
    assert done.stdout.startswith("allegro_right: 16 joints")
