"""The evaluation: operators, the workspace sweep, the per-operator comparison and the tables."""

from __future__ import annotations

import csv
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot import config, factory
from respilot.config import load_config
from respilot.evaluation.operators import hand_width_m, paper_operators
from respilot.evaluation.report import markdown_tables, summary, table_rows, write_workspace_report
from respilot.evaluation.sweep import workspace_sweep
from respilot.evaluation.workspace_eval import LABELS, METHODS, build_method, evaluate_operator
from respilot.frames import HandFrame
from respilot.glove import HUMAN_RANGE_RAD
from respilot.hands.robot import RobotHand
from respilot.retarget.hkvm import HKVMRetargeter
from respilot.retarget.joint import JointRetargeter
from respilot.retarget.learned import LearnedRetargeter
from respilot.retarget.residual import ResidualRetargeter

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
WORKSPACE_PNG_PX = (1200, 480)  # plot_workspace: 10 x 4 in at 120 dpi


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_MAGIC and header[12:16] == b"IHDR", path
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def qualitative_png_px(n_methods: int) -> tuple[int, int]:
    """The qualitative figure's size: 1.9 in cells, the operator's column and one per method, four poses
    plus a 0.6 in title, at 110 dpi."""
    return round(1.9 * (1 + n_methods) * 110), round((1.9 * 4 + 0.6) * 110)


def csv_rows(path: Path) -> list[dict[str, Any]]:
    with path.open() as file:
        return [
            {
                "operator": r["operator"],
                "method": r["method"],
                "joint_rad4": float(r["joint_rad4"]),
                "fingertip_cm3": float(r["fingertip_cm3"]),
            }
            for r in csv.DictReader(file)
        ]


def test_five_operators_of_the_papers_sizes() -> None:
    profiles = paper_operators()
    assert len(profiles) == 5 and len({p.name for p in profiles}) == 5
    heights = [p.operator.hand_length_m for p in profiles]
    widths = [hand_width_m(p.operator.hand) for p in profiles]
    assert min(heights) == pytest.approx(0.165) and max(heights) == pytest.approx(0.185)
    assert 0.180 <= min(widths) <= 0.185 and max(widths) == pytest.approx(0.225, abs=1e-3)
    assert len({round(p.pace, 3) for p in profiles}) == 5  # individual habits
    assert all(0.06 <= p.operator.hand_breadth_m <= 0.12 for p in profiles)


def test_the_sweep_is_long_deterministic_smooth_and_human() -> None:
    profile = paper_operators()[1]
    t, angles = workspace_sweep(profile)
    _, again = workspace_sweep(profile)
    np.testing.assert_array_equal(angles, again)
    assert angles.shape[0] >= 5000 and t.shape == (angles.shape[0],)
    assert (angles >= HUMAN_RANGE_RAD[:, 0] - 1e-12).all() and (angles <= HUMAN_RANGE_RAD[:, 1] + 1e-12).all()
    assert np.abs(np.diff(angles, axis=0)).max() < np.deg2rad(8.0)  # 100 Hz, no jumps
    keypoints = profile.operator.hand.keypoints(angles)
    for tip in (8, 12, 16):  # the thumb opposes every finger, curled in and nearly straight
        distance = np.linalg.norm(keypoints[:, 4] - keypoints[:, tip], axis=1)
        close = np.flatnonzero(distance < 0.02)
        assert close.size > 0
        curl = angles[close, tip // 4 * 4 - 4 + 2]  # that finger's PIP flexion during the pinches
        assert curl.max() - curl.min() > np.deg2rad(30.0)
    other = workspace_sweep(paper_operators()[3])[1]
    assert other.shape != angles.shape or not np.array_equal(other, angles)


def test_sweep_joints_move_on_their_own_schedules() -> None:
    from respilot.evaluation.sweep import _asynchronous_progress

    rng = np.random.default_rng(3)
    progress = _asynchronous_progress(60, 0.25, rng)
    assert progress.shape == (60, 20) and (np.diff(progress, axis=0) >= -1e-12).all()
    np.testing.assert_allclose(progress[-1], 1.0)  # every joint arrives
    onset = (progress > 0.01).argmax(axis=0)
    assert onset.max() - onset.min() >= 3  # not in lockstep
    for finger_start in (4, 8, 12, 16):  # the DIP keeps the PIP's schedule
        np.testing.assert_array_equal(progress[:, finger_start + 2], progress[:, finger_start + 3])
    # a joint moves for about the nominal duration, so none is faster than in lockstep
    lockstep_peak = 1.875 / (60 / 1.25)
    assert np.diff(progress, axis=0).max() < 1.15 * lockstep_peak


def fake_evaluation(name: str, values: dict[str, tuple[float, float]]) -> dict:
    return {"operator": name, "results": {m: {"joint_rad4": j, "fingertip_cm3": f} for m, (j, f) in values.items()}}


def test_tables_and_summary_by_hand(tmp_path: Path) -> None:
    evaluations = [
        fake_evaluation("a", {"joint": (0.10, 900.0), "hkvm": (0.20, 1000.0), "resgp": (0.24, 1400.0)}),
        fake_evaluation("b", {"joint": (0.30, 800.0), "hkvm": (0.20, 1100.0), "resgp": (0.22, 1500.0)}),
    ]
    rows = table_rows(evaluations)
    mean = {r["method"]: r for r in rows if r["operator"] == "mean"}
    assert mean["resgp"]["joint_rad4"] == pytest.approx(0.23) and mean["hkvm"]["fingertip_cm3"] == pytest.approx(1050.0)
    info = summary(evaluations)
    assert info["per_operator"]["mean"]["joint_rad4"]["resgp_over_hkvm"] == pytest.approx(0.23 / 0.20)
    assert info["per_operator"]["b"]["joint_rad4"]["best_other"] == "joint"
    assert not info["resgp_highest_everywhere"]  # operator b's Joint workspace is larger
    text = markdown_tables(evaluations)
    assert "| Res-GP (ours) | 0.2300 | 1450.0 |" in text and "b: Joint exceeds Res-GP on joint_rad4" in text
    paths = write_workspace_report(evaluations, tmp_path)
    assert [p.name for p in paths] == ["workspace.md", "workspace.csv", "workspace.json", "workspace.png"]
    with (tmp_path / "workspace.csv").open() as file:
        assert file.readline().strip() == "operator,method,joint_rad4,fingertip_cm3"
    assert csv_rows(tmp_path / "workspace.csv") == rows  # every value, exactly, in table order
    assert (tmp_path / "workspace.md").read_text() == text
    written = json.loads((tmp_path / "workspace.json").read_text())
    assert written["evaluations"] == evaluations
    assert written["summary"]["per_operator"]["mean"]["joint_rad4"]["resgp_over_hkvm"] == pytest.approx(0.23 / 0.20)
    assert png_size(tmp_path / "workspace.png") == WORKSPACE_PNG_PX


def test_the_evaluated_methods_are_the_configured_ones() -> None:
    assert METHODS == tuple(config.METHODS) == factory.method_names()
    assert METHODS == ("joint", "ik", "hkvm", "dexpilot", "nn", "gp", "resnn", "resgp")  # the paper's table order
    assert set(LABELS) == set(METHODS) and LABELS["resgp"] == "Res-GP (ours)"


@pytest.fixture(scope="module")
def first_operator() -> tuple[RobotHand, dict[str, Any], dict[str, Any]]:
    """The first paper operator evaluated on Joint, HKVM and Res-GP, with what the evaluation built."""
    hand = RobotHand.load("allegro_right")
    kept: dict[str, Any] = {}
    evaluation = evaluate_operator(paper_operators()[0], hand, methods=("joint", "hkvm", "resgp"), keep=kept)
    return hand, evaluation, kept


def test_one_operator_end_to_end(first_operator: tuple[RobotHand, dict[str, Any], dict[str, Any]]) -> None:
    _, evaluation, kept = first_operator
    results = evaluation["results"]
    assert evaluation["operator"] == "operator-0" and evaluation["frames"] >= 5000
    assert evaluation["frames"] == len(kept["sweep"])
    assert list(results) == ["joint", "hkvm", "resgp"]
    for method in ("joint", "hkvm", "resgp"):
        assert results[method]["joint_rad4"] > 0 and results[method]["fingertip_cm3"] > 0
        assert sum(results[method]["fingertip_per_finger"].values()) == pytest.approx(results[method]["fingertip_cm3"])
    # Res-GP reaches more of the robot's fingertip space than its base retargeter on this operator
    assert results["resgp"]["fingertip_cm3"] > results["hkvm"]["fingertip_cm3"]


def test_the_evaluation_builds_the_methods_through_the_factory(
    first_operator: tuple[RobotHand, dict[str, Any], dict[str, Any]],
) -> None:
    hand, _, kept = first_operator
    calibration, sweep, built = kept["calibration"], kept["sweep"], kept["retargeters"]
    # calibrate_profile: the synthetic operator's matches with the shipped Res-GP settings
    assert calibration.settings == load_config("resgp") and calibration.operator == {"name": "operator-0"}
    assert calibration.direct is not None  # the GP baseline is fitted with it
    resgp = built["resgp"]
    assert isinstance(resgp, ResidualRetargeter) and isinstance(resgp.base, HKVMRetargeter)
    assert resgp.residual is calibration.residual and resgp.anchoring is not None
    assert isinstance(built["hkvm"], HKVMRetargeter) and built["hkvm"].config == load_config("hkvm")
    # Joint maps the sweep's own range of motion onto the robot's joint range
    joint = built["joint"]
    assert isinstance(joint, JointRetargeter)
    low = joint.retarget(HandFrame(0.0, sweep.min(axis=0))).q
    high = joint.retarget(HandFrame(0.0, sweep.max(axis=0))).q
    mapped = joint.robot_joints
    direct = ~joint.reversed
    np.testing.assert_allclose(low[mapped[direct]], hand.lower_rad[mapped[direct]], atol=1e-12)
    np.testing.assert_allclose(high[mapped[direct]], hand.upper_rad[mapped[direct]], atol=1e-12)
    np.testing.assert_allclose(low[mapped[~direct]], hand.upper_rad[mapped[~direct]], atol=1e-12)
    gp = build_method("gp", hand, calibration, sweep)
    assert isinstance(gp, LearnedRetargeter) and gp.model is calibration.direct


def test_build_method_trains_the_neural_baselines_for_the_given_epochs(
    first_operator: tuple[RobotHand, dict[str, Any], dict[str, Any]],
) -> None:
    pytest.importorskip("torch")
    hand, _, kept = first_operator
    for method in ("nn", "resnn"):
        retargeter = build_method(method, hand, kept["calibration"], kept["sweep"], nn_epochs=3)
        assert retargeter.name == method
        assert {t.epochs for t in retargeter.training.values()} == {3}
        assert retargeter.config.network.drop_epoch == 1  # with_epochs: the learning-rate step at 40 %


def test_qualitative_figure(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    from respilot.evaluation.qualitative import qualitative_poses, render_qualitative

    profile = paper_operators()[2]
    labels = [label for label, _ in qualitative_poses(profile)]
    assert labels == ["pinch near the palm", "pinch far from the palm", "thumb at the palm base", "fist"]
    near = profile.operator.hand.keypoints(qualitative_poses(profile)[0][1])
    assert np.linalg.norm(near[4] - near[8]) < 0.015  # it is a pinch
    path = render_qualitative(tmp_path / "q.png", profile=profile, methods=("hkvm", "resgp"))
    assert png_size(path) == qualitative_png_px(2)  # rendered where MuJoCo can, else stick figures
    pixels = imread(path)
    assert pixels.shape[:2] == qualitative_png_px(2)[::-1] and pixels[..., :3].std() > 0.05


def test_qualitative_figure_renders_the_simulated_hand_or_falls_back_to_sticks(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("matplotlib")
    render = pytest.importorskip("respilot.sim.render")
    if not render.rendering_available():
        pytest.skip(f"no offscreen rendering here: {render.rendering_unavailable_reason()}")
    from matplotlib.image import imread

    from respilot.evaluation.qualitative import render_qualitative

    hand = RobotHand.load("allegro_right")
    profile = paper_operators()[2]
    retargeters = {"hkvm": factory.build_retargeter("hkvm", hand)}  # needs no calibration
    rendered = render_qualitative(tmp_path / "r.png", profile=profile, hand=hand, retargeters=retargeters)
    sticks = render_qualitative(tmp_path / "s.png", profile=profile, hand=hand, retargeters=retargeters, style="sticks")
    assert png_size(rendered) == png_size(sticks) == qualitative_png_px(1)
    shaded, drawn = imread(rendered)[..., :3], imread(sticks)[..., :3]
    cell_px, header_px = 1.9 * 110, 0.6 * 110

    def robot(image: np.ndarray, row: int) -> np.ndarray:  # the HKVM column's cell of a pose
        top = round(header_px + cell_px * row + 0.2 * cell_px)
        return image[top : round(header_px + cell_px * (row + 1)), round(cell_px) : round(2 * cell_px)]

    for row in range(4):
        cell = robot(shaded, row)
        assert len(np.unique(cell.reshape(-1, 3).round(3), axis=0)) > 100  # shaded, not flat colours
        assert np.abs(cell - robot(drawn, row)).mean() > 0.01  # not the stick figure
    assert np.abs(robot(shaded, 0) - robot(shaded, 3)).max(axis=-1).mean() > 0.03  # a pinch is not a fist
    # the operator's column is the same skeleton in both
    assert np.abs(shaded[:, : round(cell_px)] - drawn[:, : round(cell_px)]).mean() < 0.01

    monkeypatch.setattr(render, "rendering_available", lambda: False)
    fallback = render_qualitative(tmp_path / "f.png", profile=profile, hand=hand, retargeters=retargeters)
    assert fallback.read_bytes() == sticks.read_bytes()


def test_demo_writes_a_report(tmp_path: Path, capsys) -> None:
    from respilot.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--methods", "hkvm", "resgp", "--frames", "120"]) == 0
    from respilot.bench.runner import BENCHMARKS
    from respilot.calibration.file import load_calibration
    from respilot.cli.demo import DEMO_TASK

    assert sorted(p.name for p in out.iterdir()) == sorted(
        [
            f"task_{DEMO_TASK}.mp4",
            f"task_{DEMO_TASK}.png",
            "README.md",
            "bench.json",
            "bench_pipeline.png",
            "calibration.json",
            "qualitative.png",
            "workspace.csv",
            "workspace.json",
            "workspace.md",
            "workspace.png",
        ]
    )
    written = json.loads((out / "workspace.json").read_text())
    (evaluation,) = written["evaluations"]
    assert evaluation["operator"] == paper_operators()[2].name and list(evaluation["results"]) == ["hkvm", "resgp"]
    assert csv_rows(out / "workspace.csv") == table_rows(written["evaluations"])  # the plotted values, as evaluated
    report = (out / "README.md").read_text()
    assert (out / "workspace.md").read_text() in report and "Res-GP / HKVM" in report and "pipeline_index" in report
    assert f"{evaluation['results']['resgp']['fingertip_cm3']:.1f}" in report
    bench = json.loads((out / "bench.json").read_text())
    assert list(bench["results"]) == [n for n in BENCHMARKS if n != "transport"] and bench["trajectory"]["n_frames"] == 120
    assert bench["results"]["sim"]["realtime_factor"] > 0 and bench["results"]["sim"]["contact_share"] > 0.5
    assert "## A simulated task" in report and "![" in report and f"task_{DEMO_TASK}.png" in report
    calibration = load_calibration(out / "calibration.json")
    assert calibration.settings == load_config("resgp") and calibration.operator == {"name": evaluation["operator"]}
    assert calibration.warnings  # this operator matched some poses alike (docs/calibration.md) ...
    for warning in calibration.warnings:
        assert f"- {warning}" in report  # ... and the report says so, as respilot calibrate would
    assert png_size(out / "workspace.png") == WORKSPACE_PNG_PX
    assert png_size(out / "qualitative.png") == qualitative_png_px(2)
    assert "demo report" in capsys.readouterr().out


def _real_style_files(tmp_path: Path, *, keypoints_only: bool) -> tuple[Path, Path, int]:
    """A recorded sweep as a real operator's would arrive (camera keypoints in a camera frame, or glove
    angles only; a tracking dropout) and that operator's calibration file."""
    from respilot.calibration.file import save_calibration
    from respilot.calibration.fit import calibrate
    from respilot.calibration.poses import load_pose_library

    hand = RobotHand.load("allegro_right")
    profile = paper_operators()[3]
    library = load_pose_library(hand=hand)
    calibration = calibrate(profile.operator.calibrate(library), hand, library, operator={"name": "real-op"})
    calibration_path = tmp_path / "calibration.json"
    save_calibration(calibration, calibration_path)
    t, angles = workspace_sweep(profile)
    t, angles = t[::6], angles[::6]  # ~1,300 frames: keeps the test short
    recording_path = tmp_path / "sweep.npz"
    if keypoints_only:
        rotation, _ = np.linalg.qr(np.random.default_rng(4).normal(size=(3, 3)))
        keypoints = profile.operator.hand.keypoints(angles) @ rotation.T + np.array([0.3, -0.1, 0.6])
        keypoints[100:103] = np.nan  # the tracker lost the hand for three frames
        np.savez(recording_path, t=t, keypoints=keypoints)
    else:
        angles = angles.copy()
        angles[50] = np.nan
        np.savez(recording_path, t=t, glove_angles=angles)
    return recording_path, calibration_path, len(t)


@pytest.mark.parametrize("keypoints_only", [True, False])
def test_evaluate_a_real_operators_recording(tmp_path: Path, keypoints_only: bool) -> None:
    from respilot.evaluation.workspace_eval import evaluate_recording

    recording, calibration, n = _real_style_files(tmp_path, keypoints_only=keypoints_only)
    hand = RobotHand.load("allegro_right")
    evaluation = evaluate_recording(recording, calibration, hand, methods=("joint", "hkvm", "resgp"))
    skipped = 3 if keypoints_only else 1
    assert evaluation["operator"] == "real-op" and evaluation["skipped_frames"] == skipped
    assert evaluation["frames"] == n - skipped
    results = evaluation["results"]
    assert all(results[m]["joint_rad4"] > 0 and results[m]["fingertip_cm3"] > 0 for m in ("joint", "hkvm", "resgp"))
    assert results["resgp"]["fingertip_cm3"] > results["hkvm"]["fingertip_cm3"]


def test_evaluate_workspace_cli_on_recordings(tmp_path: Path, capsys) -> None:
    from respilot.cli import main

    recording, calibration, _ = _real_style_files(tmp_path, keypoints_only=True)
    out = tmp_path / "report"
    argv = ["evaluate", "workspace", "--recording", str(recording), "--calibration", str(calibration)]
    assert main([*argv, "--name", "subject-0", "--methods", "joint", "resgp", "--out", str(out)]) == 0
    with (out / "workspace.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert {r["operator"] for r in rows} == {"subject-0", "mean"} and {r["method"] for r in rows} == {"joint", "resgp"}
    assert main([*argv, "--recording", str(recording), "--out", str(out)]) == 2  # two recordings, one calibration
    assert "one --calibration per --recording" in capsys.readouterr().err
    short = tmp_path / "short.npz"
    np.savez(short, glove_angles=np.zeros((20, 20)))
    assert main(["evaluate", "workspace", "--recording", str(short), "--calibration", str(calibration)]) == 2
    assert "only 20 usable frames" in capsys.readouterr().err


def test_evaluate_qualitative_cli(tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    from respilot.cli import main

    out = tmp_path / "q.png"
    assert main(["evaluate", "qualitative", "--out", str(out), "--methods", "hkvm", "resgp"]) == 0
    assert png_size(out) == qualitative_png_px(2)  # the operator's column and the two methods'
    assert f"wrote {out}" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ["q.png"]  # written atomically


def test_evaluate_cli_rejects_bad_arguments(capsys) -> None:
    from respilot.cli import main

    for argv in (["--operators", "0"], ["--operators", "6"], ["--methods", "hkvm", "dexpiolt"]):
        with pytest.raises(SystemExit) as exit_info:
            main(["evaluate", "workspace", *argv])
        assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--operators" in err and "invalid choice: 'dexpiolt'" in err


def test_parallel_evaluation_gives_the_serial_results() -> None:
    from respilot.evaluation.workspace_eval import HandSource, evaluate_operators

    profiles = paper_operators()[:2]
    serial = evaluate_operators(profiles, HandSource(), methods=("joint", "resgp"), jobs=1)
    parallel = evaluate_operators(profiles, HandSource(), methods=("joint", "resgp"), jobs=2)
    assert [e["operator"] for e in parallel] == ["operator-0", "operator-1"]
    for a, b in zip(serial, parallel, strict=True):
        assert a["frames"] == b["frames"]
        for method in ("joint", "resgp"):
            assert a["results"][method]["joint_rad4"] == b["results"][method]["joint_rad4"]
            assert a["results"][method]["fingertip_cm3"] == b["results"][method]["fingertip_cm3"]
