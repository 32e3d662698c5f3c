"""Guided calibration: the hold-still state machine on synthetic frame streams, the prompters, and a whole
session with a synthetic operator streaming over Zenoh from another process."""

from __future__ import annotations

import argparse
import io
import multiprocessing
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.calibration.fit import coverage_warnings
from respilot.calibration.guided import GuidedCalibration, GuidedEvent
from respilot.calibration.guided_link import format_status_message, parse_status_message
from respilot.calibration.guided_session import GuidedSession
from respilot.calibration.hold import HoldThresholds, RestDetector, hold_spread_deg
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.pose_image import PoseImageWriter
from respilot.calibration.poses import load_pose_library
from respilot.calibration.prompt import CalibrationPrompter, TerminalPrompter
from respilot.calibration.synthetic_stream import REACTION_S, StreamingOperator, stream_operator
from respilot.errors import InvalidInputError, UnknownNameError
from respilot.hands.human_poses import OPEN

LIBRARY = load_pose_library()
RATE_HZ = 120.0
PAPER_SESSION_S = 4.5 * 60  # the paper's calibration time


def _run(
    machine: GuidedCalibration, operator: StreamingOperator, *, until: Any = None, limit_s: float = 400.0
) -> list[GuidedEvent]:
    """Feed the operator's frames to the machine, telling the operator every event, until ``until(events)``."""
    events: list[GuidedEvent] = []
    while not machine.finished and operator.t_s < limit_s:
        times, angles, keypoints = operator.frames(1)
        for event in machine.feed(float(times[0]), angles[0], None if keypoints is None else keypoints[0]):
            events.append(event)
            operator.notify(event.status, event.pose_id)
        if until is not None and until(events):
            break
    return events


def _stream(machine: GuidedCalibration, t0_s: float, angles_rad: np.ndarray) -> list[GuidedEvent]:
    """Feed (N, 20) angles at 120 Hz from ``t0_s``."""
    events = []
    for k, angles in enumerate(angles_rad):
        events += machine.feed(t0_s + k / RATE_HZ, angles)
    return events


def _statuses(events: list[GuidedEvent]) -> list[str]:
    return [e.status for e in events]


def test_steady_operator_takes_every_pose_within_the_paper_time() -> None:
    operator = StreamingOperator(SyntheticOperator(seed=1), LIBRARY, keypoints=False)
    machine = GuidedCalibration(LIBRARY)
    events = _run(machine, operator)
    result = machine.result()
    assert machine.finished and not result.quit
    assert [s.pose_id for s in result.samples] == [p.id for p in LIBRARY.poses]
    assert result.rejected == 0 and result.timeouts == 0 and not result.skipped
    assert _statuses(events).count("accepted") == 24 and events[-1].status == "done"
    assert result.duration_s <= PAPER_SESSION_S
    # each pose: the reaction, a one-second move, the rest window (which closes as the move ends) and the hold
    assert 24 * (REACTION_S + 1.0 + 1.0) < result.duration_s < 24 * (REACTION_S + 1.0 + 0.3 + 1.0)
    for sample in result.samples:  # the mean of the hold is the pose the operator aimed at, tremor averaged out
        error_deg = np.rad2deg(np.abs(sample.glove_angles_rad - operator.targets[sample.pose_id])).max()
        assert error_deg < 1.0, (sample.pose_id, error_deg)
    assert max(result.spread_deg.values()) < 0.5
    assert all(s.keypoints_palm_m is None for s in result.samples)


def test_unsteady_hold_is_rejected_and_taken_again() -> None:
    pose_id = LIBRARY.poses[1].id
    operator = StreamingOperator(SyntheticOperator(), LIBRARY, unsteady_pose=pose_id)
    machine = GuidedCalibration(LIBRARY)
    events = _run(machine, operator, until=lambda ev: any(e.status == "accepted" and e.pose_id == pose_id for e in ev))
    mine = [e for e in events if e.pose_id == pose_id]
    assert _statuses(mine) == ["pose", "holding", "rejected", "holding", "accepted"]
    assert "hold again" in mine[2].message and "deg" in mine[2].message
    # the retry waits for the operator to react to the message (0.5 s) and the hand to settle again
    assert mine[3].t_s - mine[2].t_s >= machine.thresholds.response_s + machine.thresholds.rest_window_s
    result = machine.result()
    assert result.attempts[pose_id] == 2 and result.rejected == 1
    assert result.samples[-1].keypoints_palm_m is not None and result.samples[-1].keypoints_palm_m.shape == (21, 3)


def test_spread_threshold_in_degrees() -> None:
    t = np.arange(int(1.5 * RATE_HZ)) / RATE_HZ
    pose = OPEN + np.deg2rad(10.0)
    tremor = pose + np.deg2rad(1.0) * np.sin(2 * np.pi * 10 * t)[:, None]  # 1 deg tremor: std 0.7 deg
    assert hold_spread_deg(tremor)[0] == pytest.approx(1.0 / np.sqrt(2), rel=0.02)
    sag = pose + np.deg2rad(8.0) * (t / 1.5)[:, None] * (np.arange(20) == 5)  # one channel sags 8 deg over 1.5 s
    spread, channel = hold_spread_deg(sag)
    assert spread > 1.5 and channel == "index_mcp_flex"
    rest = RestDetector(HoldThresholds())
    for k in range(40):  # a 2 deg step within the window is rest; 4 deg is motion
        rest.push(k / RATE_HZ, pose + np.deg2rad(2.0 if k > 30 else 0.0))
    assert rest.at_rest and rest.range_deg == pytest.approx(2.0)
    rest.push(40 / RATE_HZ, pose + np.deg2rad(4.0))
    assert rest.moving and not rest.at_rest


def test_a_hand_already_in_the_pose_is_taken_after_the_still_start() -> None:
    machine = GuidedCalibration(LIBRARY)
    still = np.tile(LIBRARY.poses[0].human_angles_rad, (int(10 * RATE_HZ), 1))
    events = _stream(machine, 100.0, still)
    holding = next(e for e in events if e.status == "holding")
    accepted = next(e for e in events if e.status == "accepted")
    assert holding.t_s == pytest.approx(100.0 + machine.thresholds.still_start_s, abs=1.5 / RATE_HZ)
    assert accepted.t_s - holding.t_s == pytest.approx(1.0, abs=1.5 / RATE_HZ)
    assert machine.result().started_s == 100.0


def test_redo_takes_back_the_previous_pose() -> None:
    operator = StreamingOperator(SyntheticOperator(), LIBRARY)
    machine = GuidedCalibration(LIBRARY)
    _run(machine, operator, until=lambda ev: _statuses(ev).count("accepted") == 3)
    assert machine.current_index == 3 and len(machine.result().samples) == 3
    events = machine.command("redo")
    assert _statuses(events) == ["redo", "pose"] and events[1].index == 2
    assert [s.pose_id for s in machine.result().samples] == [p.id for p in LIBRARY.poses[:2]]
    for event in events:
        operator.notify(event.status, event.pose_id)
    later = _run(machine, operator, until=lambda ev: _statuses(ev).count("accepted") == 2)
    assert [(e.status, e.index) for e in later if e.status in ("accepted", "pose")] == [
        ("accepted", 2),
        ("pose", 3),
        ("accepted", 3),
        ("pose", 4),
    ]
    assert machine.result().attempts[LIBRARY.poses[2].id] == 2 and machine.result().redos == 1
    first = GuidedCalibration(LIBRARY)  # at the first pose, redo starts it over
    first.feed(0.0, OPEN)
    assert [(e.status, e.index) for e in first.command("redo")] == [("redo", 0), ("pose", 0)]


def test_skip_leaves_a_pose_out_and_the_fit_warns() -> None:
    operator = StreamingOperator(SyntheticOperator(), LIBRARY, keypoints=False)
    machine = GuidedCalibration(LIBRARY)
    machine.feed(0.0, operator.frames(1)[1][0])
    skipped_id = LIBRARY.poses[0].id
    events = machine.command("skip")
    assert [(e.status, e.index) for e in events] == [("skipped", 0), ("pose", 1)]
    operator.notify("pose", LIBRARY.poses[1].id)
    events = _run(machine, operator)
    assert events[-1].status == "done" and skipped_id in events[-1].message
    result = machine.result()
    assert result.skipped == (skipped_id,) and len(result.samples) == 23
    assert any(skipped_id in warning and "missing" in warning for warning in coverage_warnings(result.samples, LIBRARY))


def test_a_pose_not_taken_in_time_is_prompted_again() -> None:
    machine = GuidedCalibration(LIBRARY)
    t = np.arange(int(65 * RATE_HZ)) / RATE_HZ
    waving = OPEN + np.deg2rad(10.0) * (1 + np.sin(2 * np.pi * 1.5 * t))[:, None]  # never still
    events = _stream(machine, 0.0, waving)
    assert _statuses(events) == ["pose", "timeout", "pose", "timeout", "pose"]
    assert [round(e.t_s) for e in events] == [0, 30, 30, 60, 60]
    assert events[2].message.startswith("again: ") and events[2].index == 0
    events = _stream(machine, t[-1] + 1 / RATE_HZ, np.tile(OPEN, (int(1.5 * RATE_HZ), 1)))
    assert _statuses(events) == ["holding", "accepted", "pose"] and machine.result().timeouts == 2


def test_frame_gap_quit_and_bad_input() -> None:
    machine = GuidedCalibration(LIBRARY)
    _stream(machine, 0.0, np.tile(OPEN, (int(8.5 * RATE_HZ), 1)))  # still: holding from 8 s
    assert machine.hold_progress > 0
    events = machine.feed(8.5 + 0.5, OPEN)  # the glove dropped out for half a second
    assert _statuses(events) == ["rejected"] and "no frames" in events[0].message
    assert machine.feed(8.9, OPEN) == []  # older than the newest: ignored
    assert _statuses(machine.command("quit")) == ["quit"]
    assert machine.finished and machine.result().quit and machine.feed(10.0, OPEN) == []
    with pytest.raises(InvalidInputError, match="unknown calibration command 'undo'"):
        machine.command("undo")
    with pytest.raises(InvalidInputError, match="finite"):
        GuidedCalibration(LIBRARY).feed(float("nan"), OPEN)
    with pytest.raises(InvalidInputError, match="glove angles, keypoints or both"):
        GuidedCalibration(LIBRARY).feed(0.0)
    with pytest.raises(InvalidInputError, match="steady_std_deg"):
        HoldThresholds(steady_std_deg=0.0)
    with pytest.raises(UnknownNameError, match="pinch_pinky"):
        StreamingOperator(SyntheticOperator(), LIBRARY, unsteady_pose="pinch_pinky")
    with pytest.raises(InvalidInputError, match="speed must be positive"):
        stream_operator(None, "guidedbot", StreamingOperator(SyntheticOperator(), LIBRARY), speed=0.0)


def test_keypoint_only_frames_use_the_inverse_hand_model() -> None:
    operator = StreamingOperator(SyntheticOperator(), LIBRARY)
    machine = GuidedCalibration(LIBRARY)
    while machine.result().samples == () and operator.t_s < 10:
        times, _, keypoints = operator.frames(1)
        assert keypoints is not None
        for event in machine.feed(float(times[0]), None, keypoints[0]):
            operator.notify(event.status, event.pose_id)
    (sample,) = machine.result().samples
    target = operator.targets[sample.pose_id]
    assert np.rad2deg(np.abs(sample.glove_angles_rad - target)).max() < 3.0


def test_status_messages_round_trip() -> None:
    event = GuidedEvent("rejected", 1.0, 2, "pinch_index_far", "unsteady: hold again")
    text = format_status_message(event, 24)
    assert text == "3/24 pinch_index_far: unsteady: hold again"
    parsed = parse_status_message("rejected", text)
    assert (parsed.index, parsed.total, parsed.pose_id, parsed.text) == (2, 24, "pinch_index_far", "unsteady: hold again")
    assert parse_status_message("done", "24 of 24 poses taken").index == -1


class _ScriptedOperator:
    """A prompter whose operator skips pose 2 when it is shown and quits at pose 3 (the Protocol's other side)."""

    def __init__(self) -> None:
        self.shown: list[tuple[int, str, str]] = []
        self._pending: list[str] = []

    def show_calibration_pose(
        self, index: int, total: int, pose_id: str, instruction: str, robot_q_rad: Any, human_keypoints_m: Any, state_text: str
    ) -> None:
        assert total == 24 and robot_q_rad.shape == (16,) and human_keypoints_m.shape == (21, 3)
        if not self.shown or self.shown[-1][0] != index:
            self._pending += {1: ["skip"], 2: ["quit"]}.get(index, [])
        self.shown.append((index, pose_id, state_text))

    def poll_commands(self) -> list[str]:
        out, self._pending = self._pending, []
        return out


def test_session_shows_prompts_writes_pictures_and_takes_commands(allegro: Any, tmp_path: Path) -> None:
    library = load_pose_library(hand=allegro)
    out = io.StringIO()
    terminal = TerminalPrompter(out, read_keys=False)
    scripted = _ScriptedOperator()
    assert isinstance(terminal, CalibrationPrompter) and isinstance(scripted, CalibrationPrompter)
    images = PoseImageWriter(tmp_path / "poses", hand=allegro, library=library, style="sticks", background=False)
    session = GuidedSession(library, prompters=(terminal, scripted), images=images)
    for k in range(int(10 * RATE_HZ)):  # a hand already in the first pose: taken after the still start
        session.put_frame(10.0 + k / RATE_HZ, library.poses[0].human_angles_rad, None)
    result = session.run(timeout_s=60.0)
    images.close()
    assert images.errors == []
    assert _statuses(session.events) == ["pose", "holding", "accepted", "pose", "skipped", "pose", "quit"]
    assert result.quit and [s.pose_id for s in result.samples] == [library.poses[0].id]
    assert result.skipped == (library.poses[1].id,)
    text = out.getvalue()
    assert f"pose 1/24 {library.poses[0].id}: {library.poses[0].instruction}" in text
    assert "calibrates thumb, index: move into the pose and hold still" in text and "accepted: steady within" in text
    assert any(state.startswith("holding [") for _, _, state in scripted.shown)
    pictures = sorted(p.name for p in (tmp_path / "poses").iterdir())
    assert pictures == ["01_pinch_index_near.png", "02_pinch_index_half.png", "03_pinch_index_far.png", "current.png"]
    assert (tmp_path / "poses" / "current.png").read_bytes() == (tmp_path / "poses" / pictures[2]).read_bytes()


def test_terminal_keys_become_commands() -> None:
    prompter = TerminalPrompter(io.StringIO(), keys_stream=io.StringIO("rxsq"))
    got: list[str] = []
    deadline = time.monotonic() + 5
    while len(got) < 3 and time.monotonic() < deadline:
        got += prompter.poll_commands()
        time.sleep(0.01)
    prompter.close()
    assert got == ["redo", "skip", "quit"]


def _operator_process(port: int, speed: float, unsteady: str, redo: str, conn: Any) -> None:
    from respilot.cli.calibrate_guided import register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    args = parser.parse_args(
        ["calibration-operator", "--listen", f"tcp/127.0.0.1:{port}", "--no-multicast", "--robot", "guidedbot"]
        + ["--speed", str(speed), "--unsteady-pose", unsteady, "--redo-pose", redo, "--operator-seed", "2", "--quiet"]
    )
    conn.send(args.run(args))


def _calibrate_parser() -> argparse.ArgumentParser:
    """The ``respilot`` command's parser (``calibrate --source`` as users call it)."""
    from respilot.cli import build_parser

    return build_parser()


def _wait_for_port(port: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with socket.socket() as probe:
            if probe.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.05)
    return False


def test_guided_calibration_over_zenoh_from_another_process(tmp_path: Path, capsys: Any) -> None:
    pytest.importorskip("zenoh")
    from respilot.calibration.file import load_calibration
    from respilot.cli.calibrate_guided import run_guided
    from respilot.transport.session import free_tcp_port

    port, speed, unsteady, redo = free_tcp_port(), 10.0, "pinch_middle_half", "thumb_out"
    context = multiprocessing.get_context("spawn")
    parent, child = context.Pipe()
    process = context.Process(target=_operator_process, args=(port, speed, unsteady, redo, child), daemon=True)
    wall_start = time.monotonic()
    process.start()
    try:
        assert _wait_for_port(port, 30.0), "the synthetic operator did not start listening"
        out = tmp_path / "op.json"
        quick = tmp_path / "quick.yaml"  # the session is under test, not the fit: one cold start per pose, no restarts
        quick.write_text("method: resgp\nbase: hkvm\nlabels: cold\ngp:\n  restarts: 0\n")
        args = _calibrate_parser().parse_args(
            ["calibrate", "--source", "zenoh", "--operator", "guided-test", "--out", str(out), "--robot", "guidedbot"]
            + [
                "--preset",
                str(quick),
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--no-multicast",
                "--no-keys",
                "--session-timeout-s",
                "120",
            ]
        )
        assert run_guided(args) == 0, capsys.readouterr()
        wall_s = time.monotonic() - wall_start  # the operator's start, the session and the fit
        assert parent.poll(30.0) and parent.recv() == 0
    finally:
        process.join(10.0)
        if process.is_alive():
            process.kill()
    calibration = load_calibration(out)
    guided = calibration.operator["guided"]
    assert calibration.operator["name"] == "guided-test"
    assert [s.pose_id for s in calibration.samples] == [p.id for p in LIBRARY.poses]
    assert guided["duration_s"] <= PAPER_SESSION_S
    # the unsteady hold was rejected and taken again (once more if a loaded machine delays the news to the operator;
    # on a loaded machine another pose's hold can be rejected too, or cut short by a gap in the frames: each of those
    # is one more attempt at that pose)
    extra_attempts = sum(count - 1 for count in guided["attempts"].values())
    assert guided["rejected"] >= 1 and guided["attempts"][unsteady] >= 2
    assert extra_attempts >= guided["rejected"] + guided["redos"]
    assert guided["skipped"] == [] and guided["timeouts"] == 0
    # the operator asked for a redo over the network after thumb_out was taken: it was taken again
    assert guided["redos"] == 1 and guided["attempts"][redo] >= 2
    # every pose is the operator's own take of it, not the previous pose held on
    assert not [w for w in calibration.warnings if "same hand shape" in w]
    assert all(s.keypoints_palm_m is not None for s in calibration.samples)
    printed = capsys.readouterr()
    assert "session " in printed.out and "wrote" in printed.out
    print(
        f"guided session {guided['duration_s']:.1f} s source time, {wall_s:.1f} s wall (speed {speed}), "
        f"at most {guided['max_lag_s']:.2f} s behind"
    )


def test_frames_without_a_device_time_are_timed_by_their_send_time(allegro: Any) -> None:
    """The Manus ROS 2 message has no sample time: the session clocks such frames by the sender's send time."""
    from respilot.frames import HandFrame
    from respilot.io.live_frames import ReceivedFrame

    library = load_pose_library(hand=allegro)
    scripted = _ScriptedOperator()
    session = GuidedSession(library, prompters=(scripted,))
    angles = library.poses[0].human_angles_rad
    for k in range(int(10 * RATE_HZ)):  # the first pose, held, frames stamped only by their send time
        session.on_received(ReceivedFrame(HandFrame(5.0 + k, angles), k, 1000.0 + k / RATE_HZ, float("nan")))
    result = session.run(timeout_s=60.0)
    assert [s.pose_id for s in result.samples] == [library.poses[0].id]  # taken: the clock was the send time
    assert result.quit
