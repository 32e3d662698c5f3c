"""The simulated tasks with pinch intent in place of the scripts' pedal presses (method ``resgp_intent``).

Four cheap tasks (Rot H, Wrench, Card, Pivot) run with Res-GP and the script's pedal presses (``resgp``) and with
Res-GP plus pinch intent and no pedal (``resgp_intent``), both measured here: the intent pipeline is built from
the task calibration, no pedal press reaches it, it plays the same scripted hand, and it scores at least what the
pedal run scores. Where the intent does not engage every finger the script presses, the test names why (Rot H:
its ring tip stays 31 mm from the thumb, the close threshold is 28.9 mm; Pivot: the script holds three
constraints at once, the intent engages one finger at a time) and fails once that changes, so the docs are
updated with it. See docs/simulation.md, "Pinch intent in place of pedals".
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")

from respilot.cli import main
from respilot.factory import intent_for
from respilot.hands.robot import RobotHand
from respilot.pipeline import load_command_recording
from respilot.pipeline.core import PipelineResult
from respilot.sim.record import load_sim_record
from respilot.sim.run import TaskRun, has_intent, run_task, task_calibration, task_pipeline
from respilot.sim.tasks import get_task

TASKS = ("rot_h", "wrench", "card", "pivot")
"""Cheap tasks (about 10-30 s of wall time for both runs each on one core)."""

NOT_ENGAGED = {
    "rot_h": "the scripted ring finger stays 31 mm from the thumb while its pedal is on (close threshold 28.9 mm)",
    "pivot": "the script holds index, middle and ring at once; the intent engages one finger at a time (the middle)",
}


class Played:
    """One task run with every pipeline result kept."""

    def __init__(self, run: TaskRun, results: list[PipelineResult]) -> None:
        self.run, self.results = run, results

    def engaged(self) -> set[str]:
        """The fingers the pinch intent engaged at some frame."""
        return {finger for r in self.results for finger, state in r.intent_states if state == "intent"}


@pytest.fixture(scope="module")
def runs(allegro: RobotHand) -> dict[tuple[str, str], Played]:
    calibration = task_calibration(allegro)
    played = {}
    for task_name in TASKS:
        for method in ("resgp", "resgp_intent"):
            results: list[PipelineResult] = []
            pipeline = task_pipeline(method, allegro, calibration)
            run = run_task(get_task(task_name), pipeline, method=method, on_result=results.append)
            played[task_name, method] = Played(run, results)
    return played


def test_the_intent_pipeline_comes_from_the_task_calibration(allegro: RobotHand) -> None:
    calibration = task_calibration(allegro)
    pipeline = task_pipeline("resgp_intent", allegro, calibration)
    assert has_intent("resgp_intent") and not has_intent("resgp")
    expected = intent_for("resgp_intent", calibration, allegro)
    assert pipeline.intent is not None and expected is not None
    assert pipeline.intent.thresholds == expected.thresholds
    assert pipeline.projector.config.self_collision_margin_m == pytest.approx(0.001)
    plain = task_pipeline("resgp", allegro, calibration)
    assert plain.intent is None and plain.projector.config.self_collision_margin_m is None


@pytest.mark.parametrize("task_name", TASKS)
def test_intent_runs_take_no_pedal_press(runs: dict[tuple[str, str], Played], task_name: str) -> None:
    script = get_task(task_name).script()
    pedal, intent = runs[task_name, "resgp"], runs[task_name, "resgp_intent"]
    assert sum(len(r.toggles) for r in pedal.results) == len(script.pedal) > 0  # the pedal run pressed them all
    assert all(r.toggles == () for r in intent.results)
    assert all(r.intent_states for r in intent.results) and not any(r.intent_states for r in pedal.results)
    assert not any(state == "pedal" for r in intent.results for _, state in r.intent_states)
    for played in (pedal, intent):
        assert played.run.trace.error == ""
        assert played.run.simulated_s == pytest.approx(script.duration_s, abs=0.01)
    # the intent's R_c is what the pipeline constrained, frame by frame
    for result in intent.results:
        assert set(result.constrained) == {f for f, state in result.intent_states if state in ("intent", "pedal")}


@pytest.mark.parametrize("task_name", TASKS)
def test_intent_scores_at_least_the_pedal_run(runs: dict[tuple[str, str], Played], task_name: str) -> None:
    pedal, intent = runs[task_name, "resgp"].run.score, runs[task_name, "resgp_intent"].run.score
    assert intent.score >= pedal.score, f"pedal {pedal.score:g} ({pedal.reason}); intent {intent.score:g} ({intent.reason})"


@pytest.mark.parametrize("task_name", TASKS)
def test_intent_engages_where_the_scripted_hand_pinches(runs: dict[tuple[str, str], Played], task_name: str) -> None:
    pressed = set(get_task(task_name).script().fingers_used())
    engaged = runs[task_name, "resgp_intent"].engaged()
    assert engaged, "the intent never engaged"
    if task_name in NOT_ENGAGED:  # known: the script's presses are not where its hand pinches (see NOT_ENGAGED)
        assert not pressed <= engaged, f"now engaged as pressed ({sorted(engaged)}): update NOT_ENGAGED and the docs"
    else:
        assert pressed <= engaged, f"the script pressed {sorted(pressed)}, the intent engaged {sorted(engaged)}"


def test_teleop_sim_with_pinch_intent_plays_without_the_pedal(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], runs: dict[tuple[str, str], Played]
) -> None:
    out = tmp_path / "run.npz"
    code = main(["teleop", "--sim", "rot_h", "--method", "resgp_intent", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "pinch intent in place of its pedal" in captured.err and "rot_h: score" in captured.out
    record, commands = load_sim_record(out), load_command_recording(out)
    assert record.method == "resgp_intent" and record.error == ""
    # the same run as in process: the scripted hand through Res-GP with intent, no pedal
    expected = runs["rot_h", "resgp_intent"].run
    assert record.score == expected.score.score
    np.testing.assert_array_equal(commands.constrained, expected.trace.constrained)
    ring = commands.constrained_fingers.index("ring")
    pedal_trace = runs["rot_h", "resgp"].run.trace
    after_press = (pedal_trace.t > 2.35) & (pedal_trace.t < 8.9)
    assert pedal_trace.constrained[after_press, ring].all()  # the pedal run's ring constraint ...
    assert not commands.constrained[:, ring].any()  # ... is not pressed here, and the hand does not pinch it
    assert commands.constrained.any()  # the intent engages elsewhere (the middle finger, 7.6-9.2 s)


def test_evaluate_tasks_takes_resgp_intent(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], runs: dict[tuple[str, str], Played]
) -> None:
    out = tmp_path / "tasks"
    argv = ["evaluate", "tasks", "--tasks", "rot_h", "--methods", "resgp_intent", "--video", "none", "--jobs", "1"]
    code = main([*argv, "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    entry = json.loads((out / "tasks.json").read_text())["results"]["resgp_intent"]["rot_h"]
    assert entry["score"] == runs["rot_h", "resgp_intent"].run.score.score
    path = out / "records" / "rot_h_resgp_intent.npz"
    assert load_sim_record(path).method == "resgp_intent"
    constrained = load_command_recording(path).constrained
    np.testing.assert_array_equal(constrained, runs["rot_h", "resgp_intent"].run.trace.constrained)  # no pedal
    assert "| Res-GP + pinch intent |" in (out / "tasks.md").read_text()
