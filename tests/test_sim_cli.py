"""The simulation on the command line: teleop --sim (scripted and from a recording), evaluate tasks, the run record."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.cli import main
from respilot.hands.human import HumanHand
from respilot.pipeline import load_command_recording
from respilot.sim.record import load_sim_record

pytest.importorskip("mujoco")


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_teleop_sim_options_need_sim(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.npz"
    code, _, err = run(capsys, "teleop", "--out", out)
    assert code == 2 and "needs --recording (or --source zenoh, or --sim TASK" in err
    recording = tmp_path / "rec.npz"
    t, angles = benchmark_trajectory(20, seed=1)
    np.savez(recording, t=t, glove_angles=angles)
    code, _, err = run(capsys, "teleop", "--recording", recording, "--out", out, "--video", tmp_path / "v.mp4")
    assert code == 2 and "--video records the simulated hand: it needs --sim TASK" in err
    code, _, err = run(capsys, "teleop", "--recording", recording, "--out", out, "--viewer")
    assert code == 2 and "--viewer shows the simulated hand: it needs --sim TASK" in err
    assert not out.exists()


def test_teleop_sim_from_a_recording_with_scripted_toggles(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    t, angles = benchmark_trajectory(150, seed=2)  # 1.5 s at 100 Hz
    recording = tmp_path / "rec.npz"
    np.savez(recording, t=t + 50.0, glove_angles=angles, keypoints=HumanHand().keypoints(angles))
    out = tmp_path / "run.npz"
    code, stdout, err = run(capsys, "teleop", "--sim", "rot_v", "--recording", recording, "--toggle", "0.5:index", "--out", out)
    assert code == 0, err
    assert "rot_v: score" in stdout
    record = load_sim_record(out)
    commands = load_command_recording(out)  # the command recording's reader takes it too
    assert record.task == "rot_v" and record.method == "hkvm" and record.error == ""
    assert commands.t[0] == pytest.approx(50.0) and commands.t[-1] == pytest.approx(50.0 + 1.49 + 1 / 300, abs=1e-6)
    assert record.q_sim.shape == record.q.shape == (len(commands.t), 16)
    assert np.isfinite(record.q_sim).all()
    on = commands.constrained[:, 0]
    assert not on[commands.t < 50.49].any() and on[commands.t > 50.52].all()
    # the simulated joints follow the (filtered) command
    assert np.abs(record.q_sim[-1] - record.q[-1]).max() < 0.15
    cube = record.object_pose["cube"]
    assert cube.shape == (len(commands.t), 7) and np.isfinite(cube).all()


def test_evaluate_tasks_writes_the_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "tasks"
    code, _, err = run(
        capsys, "evaluate", "tasks", "--tasks", "rot_v", "--methods", "hkvm", "resgp_no_constraints", "--video", "png",
        "--jobs", "1", "--out", out,
    )  # fmt: skip
    assert code == 0, err
    results = json.loads((out / "tasks.json").read_text())["results"]
    assert list(results) == ["hkvm", "resgp_no_constraints"]
    for method, by_task in results.items():
        assert list(by_task) == ["rot_v"]
        entry = by_task["rot_v"]
        assert entry["score"] in (0, 0.5, 1) and (entry["time_s"] is None) == (entry["score"] == 0)
        record = load_sim_record(out / "records" / f"rot_v_{method}.npz")
        assert record.score == entry["score"] and record.method == method
        assert (out / "videos" / f"rot_v_{method}.png").stat().st_size > 10_000
    table = (out / "tasks.md").read_text()
    assert "| HKVM |" in table and "Rot V" in table and "![task scores](tasks.png)" in table
    assert (out / "tasks.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
