"""The pinch intent's engagement and release in the run's status (respilot.transport.status.StatusMonitor): a real
control loop (HKVM, the pinch-intent stage, the constraint projection, the filter) on a simulated clock, fed an
operator whose thumb and index tips close from 60 mm to 5 mm and open again, twice, with a pedal press while the
second pinch is held. Each change is told once, in order, on the terminal's line format and in the MCAP recording;
a run without the intent stage tells none. And the live view's intent panel and tip colours for the same pinch."""

from __future__ import annotations

import io
import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.factory import build_pipeline, build_retargeter
from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ScriptedToggles
from respilot.optim.report import Status
from respilot.pipeline import Controller, FanOutSink, InMemorySink, LoopRunner, RecordedFrames
from respilot.pipeline.controller import Command
from respilot.pipeline.intent import PinchIntent
from respilot.transport.status import StatusMonitor, intent_change, print_status
from respilot.view.panels import intent_text

from .test_pinch_intent import pinch_keypoints

RATE_HZ = 100.0
CLOSE = list(np.linspace(60.0, 5.0, 23))
OPEN = list(np.linspace(5.0, 60.0, 23))
GAPS_MM = CLOSE + [5.0] * 10 + OPEN + CLOSE + [5.0] * 20 + OPEN
PRESS_S = (len(CLOSE) + 10 + len(OPEN) + len(CLOSE) + 10) / RATE_HZ  # in the middle of the second hold


class _Source:
    status = "live"


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


def _run(hand: RobotHand, *, intent: bool, recorder: object = None) -> tuple[StatusMonitor, list[tuple[str, str, str]], str]:
    """The loop as ``teleop --source ... --method ..._intent`` wires it: the monitor a sink and an ``on_result``."""
    heard: list[tuple[str, str, str]] = []
    printed = io.StringIO()
    listeners = [lambda *change: heard.append(change), print_status(printed)]
    if recorder is not None:
        listeners.append(recorder.write_status)  # type: ignore[attr-defined]
    monitor = StatusMonitor(_Source(), listeners)
    pipeline = build_pipeline(build_retargeter("hkvm", hand), intent=PinchIntent.default() if intent else None)
    frames = [HandFrame(k / RATE_HZ, None, pinch_keypoints(1e-3 * gap)) for k, gap in enumerate(GAPS_MM)]
    sinks = [InMemorySink(), monitor] if recorder is None else [recorder, monitor]
    callbacks = [monitor.on_result] if recorder is None else [recorder, monitor.on_result]  # type: ignore[list-item]
    runner = LoopRunner(
        Controller(hand),
        pipeline,
        RecordedFrames(frames),
        FanOutSink(*sinks),
        toggles=[ScriptedToggles([(PRESS_S, "index")])],
        on_result=lambda result: [callback(result) for callback in callbacks],
    )
    stats = runner.run(duration_s=len(frames) / RATE_HZ + 0.05, realtime=False)
    assert stats.error_count == 0, stats.errors
    return monitor, heard, printed.getvalue()


def _intent_lines(heard: list[tuple[str, str, str]]) -> list[tuple[str, str]]:
    return [(status, message.split(" ")[0]) for component, status, message in heard if component == "intent"]


EXPECTED = [
    ("index engaged", "intent"),
    ("index released", ""),
    ("index engaged", "intent"),
    ("index held open", "pedal"),
    ("index released", ""),
]


def test_engagement_and_release_are_told_once_each_in_order(hand: RobotHand) -> None:
    monitor, heard, printed = _run(hand, intent=True)
    assert _intent_lines(heard) == EXPECTED
    engaged = [message for component, status, message in heard if status == "index engaged"]
    for message in engaged:  # the gap it engaged at: below the default close threshold (29 mm), after 60 mm
        gap_mm = float(message.split()[1])
        assert 5.0 <= gap_mm < 29.5 and message.endswith(" mm"), message
    assert [m for c, s, m in heard if s == "index held open"] == ["pedal 5 mm"]
    lines = [line.split("] ", 1)[1] for line in printed.splitlines() if "] intent:" in line]
    assert lines == [
        f"intent: index engaged ({engaged[0]})",
        "intent: index released",
        f"intent: index engaged ({engaged[1]})",
        "intent: index held open (pedal 5 mm)",
        "intent: index released",
    ]
    # the other statuses are told as before, once: the source live, the command converged
    assert [(c, s) for c, s, _ in heard if c != "intent"] == [("frame_source", "live"), ("command", "converged")]
    assert sum(1 for _, c, _, _ in monitor.changes if c == "intent") == 5


def test_without_the_intent_stage_nothing_is_told_about_intent(hand: RobotHand) -> None:
    _, heard, printed = _run(hand, intent=False)  # the same hand and the same press: a plain pedal toggle
    assert _intent_lines(heard) == [] and "intent" not in printed
    assert ("command", "converged", "") in heard


def test_the_changes_are_recorded_in_the_mcap(hand: RobotHand, tmp_path: Path) -> None:
    from respilot.recording import McapRecorder, read_recording

    path = tmp_path / "intent.mcap"
    fingers = ("index", "middle", "ring")
    with McapRecorder(path, hand.joint_names, fingers) as recorder:
        _, heard, _ = _run(hand, intent=True, recorder=recorder)
    status = [m.msg for m in read_recording(path).messages if m.topic == "/respilot/status" and m.msg.source == "intent"]
    assert [(m.status, m.message) for m in status] == [(s, msg) for c, s, msg in heard if c == "intent"]
    assert [(m.status, m.message.split(" ")[0]) for m in status] == EXPECTED
    # recorded while R_c says the index is constrained: the engaged line's time is inside a constrained stretch
    constraints = [
        (m.log_time_ns, bool(m.msg.active[0])) for m in read_recording(path).messages if m.topic == "/respilot/constraints"
    ]
    stamps = [m.stamp.sec * 10**9 + m.stamp.nanosec for m in status]
    on_at = [t for t, active in constraints if active]
    assert on_at and min(on_at) - 10**7 <= stamps[0] <= max(on_at)


def test_repeats_tell_each_told_finger_again() -> None:
    repeated: list[tuple[str, str, str]] = []
    monitor = StatusMonitor(_Source(), [], repeat=[lambda *c: repeated.append(c)], repeat_period_s=0.01)

    class Result:
        intent_states = (("index", "intent"), ("middle", "held_open"), ("ring", "free"))
        intent_gaps_m = (("index", 0.012), ("middle", 0.025), ("ring", 0.09))

    monitor.on_result(Result())
    monitor.on_result(Result())  # no change: nothing new
    assert [(c, s, m) for _, c, s, m in monitor.changes] == [
        ("intent", "index engaged", "intent 12 mm"),
        ("intent", "middle held open", "pedal 25 mm"),
    ]
    time.sleep(0.02)
    monitor.write(Command(0.0, np.zeros(3), Status.CONVERGED, ""))
    assert ("intent", "index engaged", "intent 12 mm") in repeated and ("intent", "middle held open", "pedal 25 mm") in repeated
    assert not any(s.startswith("ring") for _, s, _ in repeated)  # never told: a finger that stayed free


def test_the_texts_of_each_state() -> None:
    assert intent_change("index", "intent", 0.012) == ("index engaged", "intent 12 mm")
    assert intent_change("ring", "pedal", 0.040) == ("ring engaged", "pedal 40 mm")
    assert intent_change("middle", "held_open") == ("middle held open", "pedal")
    assert intent_change("index", "free", 0.003) == ("index released", "")
    states = (("index", "intent"), ("middle", "free"), ("ring", "held_open"))
    gaps = (("index", 0.012), ("middle", 0.07), ("ring", 0.045))
    text = intent_text(states, "index: intent 12 mm, ring: held_open 45 mm", gaps)
    assert text.splitlines()[:3] == [
        "- index: **engaged by intent** (orange), 12 mm",
        "- middle: free",
        "- ring: **held open by the pedal** (teal tip), 45 mm",
    ]
    assert "reason: `index: intent 12 mm, ring: held_open 45 mm`" in text
    assert intent_text((("index", "free"),), "").endswith("reason: every finger free")


def intent_pipeline() -> object:
    """HKVM with the default pinch intent (module level: the worker process imports and builds it)."""
    return build_pipeline(build_retargeter("hkvm", RobotHand.load("allegro_right")), intent=PinchIntent.default())


def test_teleop_live_tells_the_pinch_on_the_terminal_over_zenoh_and_in_the_mcap(
    hand: RobotHand, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``teleop --source zenoh``'s own wiring (cli.teleop_live.run_live), the pipeline in a worker process: a replayed
    pinch over Zenoh, the intent lines printed, published on respilot/<robot>/status and recorded."""
    pytest.importorskip("zenoh")
    import subprocess
    import sys

    from respilot.cli import build_parser
    from respilot.cli.teleop_live import run_live
    from respilot.pipeline import ProcessWorker
    from respilot.recording import read_recording
    from respilot.transport.keys import status_key
    from respilot.transport.messages import StatusMessage, decode_message
    from respilot.transport.session import SessionOptions, free_tcp_port, open_session

    gaps = [60.0] * 10 + CLOSE + [5.0] * 20 + OPEN + [60.0] * 10
    recording = tmp_path / "pinch.npz"
    np.savez(recording, t=np.arange(len(gaps)) / RATE_HZ, keypoints=np.array([pinch_keypoints(1e-3 * g) for g in gaps]))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    code = (
        "import sys; from respilot.cli import main; "
        f"sys.exit(main(['replay', {str(recording)!r}, '--connect', {endpoint!r}, '--no-multicast', '--wait', '20']))"
    )
    replay = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    mcap = tmp_path / "run.mcap"
    status_endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"  # teleop connects to the listener: connected from the start
    listener = open_session(SessionOptions(listen=(status_endpoint,), multicast_scouting=False, gossip_scouting=False))
    argv = ["teleop", "--source", "zenoh", "--listen", endpoint, "--connect", status_endpoint, "--no-multicast"]
    args = build_parser().parse_args([*argv, "--duration", "3", "--out", str(tmp_path / "run.npz"), "--mcap", str(mcap)])
    args.realtime = True
    published: list[StatusMessage] = []
    key = status_key("allegro_right")
    subscriber = listener.declare_subscriber(
        key, lambda sample: published.append(decode_message(sample.payload.to_bytes(), StatusMessage, key))
    )
    try:
        assert run_live(args, hand, "hkvm_intent", ProcessWorker(intent_pipeline)) == 0
        _, replay_err = replay.communicate(timeout=60)
    finally:
        replay.kill()
        subscriber.undeclare()
        listener.close()
    assert replay.returncode == 0, replay_err
    err = capsys.readouterr().err
    printed = [line.split("] ", 1)[1] for line in err.splitlines() if "] intent:" in line]
    assert [line.split(" (")[0] for line in printed] == ["intent: index engaged", "intent: index released"], err
    assert printed[0].startswith("intent: index engaged (intent ") and printed[0].endswith(" mm)")
    over_zenoh = [(m.status, m.message) for m in published if m.component == "intent"]
    told = [("index engaged", printed[0].split("(", 1)[1][:-1]), ("index released", "")]
    # each change once, and between and after the changes the current state again each second (for late joiners)
    assert [change for change, _ in itertools.groupby(over_zenoh)] == told, over_zenoh
    recorded = [(m.msg.status, m.msg.message) for m in read_recording(mcap).messages if m.topic == "/respilot/status"]
    assert [r for r in recorded if r[0].startswith("index ")] == told


ORANGE, TEAL = np.array([255, 120, 0]), np.array([0, 170, 190])
PINCH_MM = CLOSE + [5.0] * 20  # closing to a held 5 mm pinch: engaged at about 29 mm


def _feed_view(hand: RobotHand, live: Any, *, intent: bool, presses: tuple[float, ...] = ()) -> None:
    """A control loop on a simulated clock with the view as its callbacks and a sink, as teleop plugs it in."""
    pipeline = build_pipeline(build_retargeter("hkvm", hand), intent=PinchIntent.default() if intent else None)
    frames = [HandFrame(k / RATE_HZ, None, pinch_keypoints(1e-3 * gap)) for k, gap in enumerate(PINCH_MM)]
    runner = LoopRunner(
        Controller(hand),
        pipeline,
        RecordedFrames(frames),
        FanOutSink(InMemorySink(), live),
        toggles=[ScriptedToggles([(t, "index") for t in presses])],
        on_frame=live.on_frame,
        on_result=live.on_result,
    )
    assert runner.run(duration_s=len(frames) / RATE_HZ + 0.05, realtime=False).error_count == 0


def _robot_colours(live: Any) -> np.ndarray:
    colours = np.zeros((len(live.geometry.shapes), 3), dtype=int)
    for handle, index in live.scene._batches:
        colours[index] = np.asarray(handle.batched_colors)
    return colours


def test_the_view_panel_and_tip_colours_follow_the_intent(hand: RobotHand) -> None:
    """What the live view sends the page (no browser; tests/test_live_view.py looks at it in Chromium): engaged by
    intent, held open by a press, and a method without the stage."""
    pytest.importorskip("viser", reason="the live view needs respilot[view] (viser)")
    from respilot.transport.session import free_tcp_port
    from respilot.view import LiveView
    from tests.waiting import wait_until

    with LiveView(hand, port=free_tcp_port(), host="127.0.0.1", rate_hz=60.0) as live:
        tips = {s.finger: i for i, s in enumerate(live.geometry.shapes) if s.is_tip}
        assert wait_until(lambda: live.pushes > 0, 10.0) and not live._intent_folder.visible
        _feed_view(hand, live, intent=True)
        assert wait_until(lambda: "engaged by intent" in live._intent.content, 10.0)
        assert live._intent_folder.visible
        assert live._intent.content.splitlines()[:3] == [
            "- index: **engaged by intent** (orange), 5 mm",
            "- middle: free",
            "- ring: free",
        ]
        assert "reason: `index: intent 5 mm`" in live._intent.content
        assert "**index** to the thumb (orange) by intent" in live._constraints.content
        assert wait_until(lambda: (_robot_colours(live)[tips["index"]] == ORANGE).all(), 10.0)
        colours = _robot_colours(live)
        assert (colours[tips["thumb"]] == ORANGE).all() and not (colours[tips["middle"]] == ORANGE).all()

        _feed_view(hand, live, intent=True, presses=(0.33,))  # a press while the pinch is held: held open
        assert wait_until(lambda: "held open by the pedal" in live._intent.content, 10.0)
        assert "- index: **held open by the pedal** (teal tip), 5 mm" in live._intent.content
        assert "index: free (held open)" in live._constraints.content and "every finger free" in live._constraints.content
        assert wait_until(lambda: (_robot_colours(live)[tips["index"]] == TEAL).all(), 10.0)
        joints = np.asarray(live.scene._joints.colors)  # the operator's keypoints: index tip teal, thumb tip not orange
        assert (joints[8] == TEAL).all() and not (joints[4] == ORANGE).all()

        _feed_view(hand, live, intent=False)  # a method without the stage: the folder goes away, nothing teal
        assert wait_until(lambda: not live._intent_folder.visible, 10.0)
        assert not (_robot_colours(live)[tips["index"]] == TEAL).all() and live.errors == []
