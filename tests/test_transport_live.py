"""respilot.transport between two processes: a peer on tcp/127.0.0.1 (a free port, multicast and gossip
scouting off) in this process and another in a spawned child, every wait bounded.
"""

from __future__ import annotations

import itertools
import multiprocessing
import time
from typing import Any

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from respilot.transport import keys, messages, ros2  # noqa: E402
from respilot.transport.messages import CommandMessage, ToggleMessage  # noqa: E402
from respilot.transport.session import free_tcp_port, loopback_options, open_session  # noqa: E402
from respilot.transport.sinks import ZenohCommandSink, ZenohFramePublisher, wait_for_subscribers  # noqa: E402
from respilot.transport.sources import ZenohFrameSource, ZenohToggleSource  # noqa: E402
from tests.test_transport import JOINTS, KEY, ROBOT, _command, _frames  # noqa: E402
from tests.waiting import wait_until  # noqa: E402

N_FRAMES = 120


def _publish_frames(port: int, n: int, rate_hz: float, conn: Any) -> None:
    session = open_session(loopback_options(port, listen=False))
    try:
        publisher = ZenohFramePublisher(session, ROBOT, block=True)
        if not wait_for_subscribers(publisher.publisher, 20.0):
            conn.send(("no subscriber", 0))
            return
        start = time.monotonic()
        for k, frame in enumerate(_frames(n)):
            delay = start + k / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.publish(frame)
        session.put(KEY, b"\x92\x01")  # one malformed payload after the frames
        time.sleep(0.2)
        conn.send(("done", publisher.sent))
    finally:
        session.close()


def _spawn(target: Any, *args: Any) -> tuple[Any, Any]:
    context = multiprocessing.get_context("spawn")
    parent, child = context.Pipe()
    process = context.Process(target=target, args=(*args, child), daemon=True)
    process.start()
    return process, parent


def test_frames_from_another_process() -> None:
    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    process = None
    try:
        source = ZenohFrameSource(session, ROBOT, stall_timeout_s=0.5, keep=1000)
        assert source.status == "waiting" and source.poll(0.0) is None
        process, conn = _spawn(_publish_frames, port, N_FRAMES, 120.0)
        assert wait_until(lambda: source.received > 0, 60.0), "no frame arrived"
        assert source.status == "live"
        assert conn.poll(60.0), "the publisher did not finish"
        assert conn.recv() == ("done", N_FRAMES)
        assert wait_until(lambda: source.malformed == 1, 10.0)
        assert "respilot/testbot/hand_frame: " in source.last_error
        received = list(source.history)
        assert [r.seq for r in received] == list(range(N_FRAMES))
        stamps = [r.frame.timestamp_s for r in received]
        assert all(b >= a for a, b in itertools.pairwise(stamps))
        assert [r.t_sent_s for r in received] == sorted(r.t_sent_s for r in received)
        for got, sent in zip(received, _frames(N_FRAMES), strict=True):
            assert got.t_source_s == sent.timestamp_s
            np.testing.assert_array_equal(got.frame.glove_angles_rad, sent.glove_angles_rad)
            np.testing.assert_array_equal(got.frame.keypoints_palm_m, sent.keypoints_palm_m)
        assert source.poll(0.0) is received[-1].frame
        assert source.origin_of(received[-1].frame.timestamp_s) == received[-1]
        assert wait_until(lambda: source.status == "stalled", 10.0)
        source.close()
    finally:
        session.close()
        if process is not None:
            _finish(process)


def _receive_commands(port: int, n: int, conn: Any) -> None:
    session = open_session(loopback_options(port, listen=True))
    got: list[Any] = []
    states: list[Any] = []
    try:
        session.declare_subscriber(keys.command_key(ROBOT), lambda s: got.append(s.payload.to_bytes()))
        js_key = keys.joint_state_key("/joint_commands")
        session.declare_subscriber(js_key, lambda s: states.append((s.payload.to_bytes(), s.attachment.to_bytes())))
        conn.send("ready")
        deadline = time.monotonic() + 30.0
        while (len(got) < n or len(states) < n) and time.monotonic() < deadline:
            time.sleep(0.005)
        commands = [messages.to_command(messages.decode_message(p, CommandMessage, "c")) for p in got]
        decoded = [(ros2.decode_joint_state(p, key_expr=js_key), ros2.parse_rmw_attachment(a)[0]) for p, a in states]
        conn.send(
            (
                [(c.time_s, c.q.tolist(), str(c.status)) for c in commands],
                [messages.decode_message(p, CommandMessage, "c").frame_seq for p in got],
                [(v.stamp_s, v.names, v.position_rad.tolist(), seq) for v, seq in decoded],
            )
        )
    finally:
        session.close()


def test_commands_to_another_process() -> None:
    port = free_tcp_port()
    process, conn = _spawn(_receive_commands, port, 10)
    session = None
    try:
        assert conn.poll(60.0) and conn.recv() == "ready"
        session = open_session(loopback_options(port, listen=False))
        sink = ZenohCommandSink(session, ROBOT, JOINTS, joint_state_topic="/joint_commands", block=True)
        assert wait_for_subscribers(sink.publisher, 20.0) and wait_for_subscribers(sink.joint_state_publisher, 20.0)
        sent = [_command(k) for k in range(10)]
        for k, command in enumerate(sent):
            sink.write(command, frame_seq=100 + k, frame_sent_s=float(k))
        assert conn.poll(60.0), "the subscriber did not answer"
        commands, frame_seqs, states = conn.recv()
        sink.close()
        assert frame_seqs == list(range(100, 110))
        assert [c[0] for c in commands] == [c.time_s for c in sent]
        assert all(np.array_equal(got[1], want.q) for got, want in zip(commands, sent, strict=True))
        assert [c[2] for c in commands] == [str(c.status) for c in sent]
        assert [s[3] for s in states] == list(range(1, 11))
        for (stamp_s, names, position, _), want in zip(states, sent, strict=True):
            assert names == JOINTS and position == want.q.tolist()
            assert stamp_s == pytest.approx(want.time_s, abs=1e-9)
    finally:
        if session is not None:
            session.close()
        _finish(process)


def _put_payloads(port: int, key_expr: str, payloads: list[bytes], conn: Any) -> None:
    session = open_session(loopback_options(port, listen=False))
    try:
        publisher = session.declare_publisher(key_expr, congestion_control=zenoh.CongestionControl.BLOCK)
        if not wait_for_subscribers(publisher, 20.0):
            conn.send("no subscriber")
            return
        for payload in payloads:
            publisher.put(payload)
        time.sleep(0.2)
        conn.send("done")
    finally:
        session.close()


def _finish(process: Any) -> None:
    process.join(10.0)
    if process.is_alive():
        process.kill()


def test_toggle_source_from_another_process() -> None:
    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    payloads = [messages.encode_message(ToggleMessage(t_s=5.0, finger="ring", source="pedal")), b"\x00"]
    process = None
    try:
        source = ZenohToggleSource(session, ROBOT)
        process, conn = _spawn(_put_payloads, port, keys.toggle_key(ROBOT), payloads)
        assert conn.poll(60.0) and conn.recv() == "done"
        assert wait_until(lambda: source.malformed == 1, 10.0) and "not a respilot message" in source.last_error
        events = source.poll(time.monotonic())
        assert [(e.finger, e.source) for e in events] == [("ring", "zenoh:pedal")] and source.live
        assert source.poll(time.monotonic()) == []
        source.close()
    finally:
        session.close()
        if process is not None:
            _finish(process)


def test_loop_runner_on_zenoh_frames(allegro: Any) -> None:
    from respilot.factory import build_pipeline
    from respilot.pipeline.controller import Controller
    from respilot.pipeline.loop import LoopRunner
    from respilot.pipeline.sinks import InMemorySink
    from respilot.retarget.hkvm import HKVMRetargeter
    from respilot.transport.sinks import frame_origin_from

    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    frames = _frames(5)
    payloads = [
        messages.encode_message(messages.hand_frame_message(f, seq=10 + i, t_sent_s=100.0 + i)) for i, f in enumerate(frames)
    ]
    process = None
    try:
        source = ZenohFrameSource(session, ROBOT)
        process, conn = _spawn(_put_payloads, port, KEY, payloads)
        assert conn.poll(60.0) and conn.recv() == "done"
        assert wait_until(lambda: source.received == 5, 10.0)
        controller = Controller(allegro)
        sink = InMemorySink()
        stats = LoopRunner(controller, build_pipeline(HKVMRetargeter(allegro)), source, sink).run(max_ticks=3, realtime=False)
        assert stats.submitted_frames == 1 and stats.frames == 1 and stats.error_count == 0
        assert frame_origin_from(controller, source)(sink.commands[-1]) == (14, 104.0)
        source.close()
    finally:
        session.close()
        if process is not None:
            _finish(process)
