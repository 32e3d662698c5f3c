"""The Manus glove as a live source: the vendor's ROS 2 message in CDR, the glove simulator publishing from
another process over Zenoh, the JSON-lines stream over a pipe and TCP (malformed, truncated, disconnect), the
teleop options, and the live buffer's reorder rule (the highest seq is kept).
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import subprocess
import sys
import threading
import time
from typing import Any

import numpy as np
import pytest

from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import MANUS_NAMES
from respilot.hands.human import HumanHand
from respilot.io.live_frames import LiveFrameSource, ReceivedFrame
from respilot.live.glove_sim import SimulatedGlove
from respilot.live.jsonl import ManusJsonlSource, sample_to_json
from respilot.live.manus import ManusSettings
from tests.waiting import wait_until

RATE_HZ = 120.0


# -- ROS 2 ----------------------------------------------------------------------------------------------


def test_ros2_message_round_trip_in_cdr() -> None:
    pytest.importorskip("rosbags")
    from respilot.live import manus_ros2

    sample = SimulatedGlove(side="left", seed=2).sample(0.4)
    data = manus_ros2.encode_manus_glove(sample, glove_id=1)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR, little-endian
    raw = manus_ros2.manus_typestore().deserialize_cdr(data, manus_ros2.MANUS_GLOVE_TYPE)
    assert (raw.glove_id, raw.side, raw.raw_node_count, raw.ergonomics_count) == (1, "Left", 25, 20)
    back = manus_ros2.decode_manus_glove(data)
    assert back.side == "Left" and [n for n, _ in back.ergonomics] == list(MANUS_NAMES)
    np.testing.assert_allclose([v for _, v in back.ergonomics], [v for _, v in sample.ergonomics], rtol=1e-6, atol=1e-5)
    assert back.raw_nodes == sample.raw_nodes  # float64 positions and quaternions, ids, types: exact
    hash_ = manus_ros2.manus_glove_type_hash()
    assert hash_.startswith("RIHS01_") and len(hash_) == 7 + 64
    key = manus_ros2.manus_glove_key("/manus_glove_1", domain_id=3)
    assert key == "3/manus_glove_1/manus_ros2_msgs::msg::dds_::ManusGlove_/*"
    assert manus_ros2.manus_glove_key(type_hash=hash_).endswith(f"::ManusGlove_/{hash_}")
    with pytest.raises(InvalidInputError, match="not a CDR manus_ros2_msgs/msg/ManusGlove"):
        manus_ros2.decode_manus_glove(data[:40])


def test_glove_sim_process_to_ros2_source() -> None:
    pytest.importorskip("zenoh")
    from respilot.live.manus_ros2 import ManusRos2Source
    from respilot.transport.session import free_tcp_port, loopback_options, open_session

    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    process = None
    try:
        source = ManusRos2Source(session, "manus_glove_1", settings=ManusSettings(side="left"), keep=1000, stall_timeout_s=1.0)
        assert source.status == "waiting"
        process = subprocess.Popen(
            [sys.executable, "-m", "respilot.cli.glove_sim", "--format", "ros2", "--topic", "manus_glove_1", "--side", "left",
             "--seed", "5", "--rate", str(RATE_HZ), "--duration", "1.0", "--malformed-every", "40",
             "--connect", f"tcp/127.0.0.1:{port}", "--listen", "tcp/127.0.0.1:0", "--no-multicast", "--wait", "30"],
            stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert wait_until(lambda: source.received > 0, 60.0), "no glove message arrived"
        assert source.status == "live"
        assert wait_until(lambda: list(source.publishers.values()) == ["manus_ros2"], 10.0)  # the glove's graph token
        _, stderr = process.communicate(timeout=60.0)
        assert process.returncode == 0, stderr
        assert "sent 120 left glove samples as ros2 to 0/manus_glove_1/manus_ros2_msgs::msg::dds_::ManusGlove_/RIHS01_" in stderr
        assert wait_until(lambda: source.received == 120 and source.malformed == 3, 10.0), (source.received, source.malformed)
        assert "not a CDR manus_ros2_msgs/msg/ManusGlove" in source.last_error
        got = list(source.history)
        assert [r.seq for r in got] == list(range(1, 121)) and source.stale == 0
        glove, hand = SimulatedGlove(side="left", seed=5), HumanHand()
        for received in got[::17]:
            angles = glove.angles_rad((received.seq - 1) / RATE_HZ)
            frame = received.frame
            assert frame.glove_angles_rad is not None and frame.keypoints_palm_m is not None
            np.testing.assert_allclose(frame.glove_angles_rad, angles, rtol=0, atol=1e-6)  # float32 degrees on the wire
            np.testing.assert_allclose(frame.keypoints_palm_m, hand.keypoints(angles), rtol=0, atol=1e-12)
        assert all(b.frame.timestamp_s >= a.frame.timestamp_s for a, b in itertools.pairwise(got))
        assert abs(got[-1].t_sent_s - time.time()) < 60.0  # the attachment's epoch send time
        # the glove process is gone, and with it its node in the ROS 2 graph: disconnected, not just quiet
        assert wait_until(lambda: source.status == "disconnected", 10.0), source.status
        assert "manus_ros2 stopped publishing /manus_glove_1" in source.disconnect_reason and not source.publishers
        source.close()
    finally:
        session.close()
        if process is not None and process.poll() is None:
            process.kill()


# -- JSON lines -----------------------------------------------------------------------------------------


def _lines(glove: SimulatedGlove, seqs: list[int]) -> list[bytes]:
    return [(sample_to_json(glove.sample(k / RATE_HZ, seq=k)) + "\n").encode() for k in seqs]


def test_jsonl_over_a_pipe_malformed_reordered_truncated_then_disconnected() -> None:
    glove = SimulatedGlove(seed=3)
    read_fd, write_fd = os.pipe()
    source = ManusJsonlSource(os.fdopen(read_fd, "rb"), keep=100, max_line_bytes=64 * 1024)
    assert source.status == "waiting"
    lines = _lines(glove, [0, 1, 2])
    lines += [b"not json\n", b"[1, 2]\n", b"\n", b'{"side": "Right"}\n']  # the blank line is skipped, not counted
    lines += [b'{"side": "Right", "ergonomics": {"ThumbMCPSpread": 1}}\n']
    lines += _lines(glove, [5, 3, 4, 6])  # 3 and 4 arrive after 5: dropped as stale
    lines += [b"x" * (70 * 1024) + b"\n"]  # longer than max_line_bytes, skipped to its end
    lines += _lines(glove, [7]) + [_lines(glove, [8])[0][:100]]  # the last line cut off by the end of the stream
    with os.fdopen(write_fd, "wb") as pipe:
        for line in lines:
            pipe.write(line)
    assert wait_until(lambda: source.status == "disconnected", 10.0), source.status
    assert source.received == 8 and source.stale == 2 and source.malformed == 6
    assert "cut off by the end of the stream" in source.last_error
    assert [r.seq for r in source.history] == [0, 1, 2, 5, 6, 7]
    latest = source.latest
    assert latest is not None and latest.seq == 7 and latest.t_source_s == 7 / RATE_HZ
    assert latest.frame.glove_angles_rad is not None
    np.testing.assert_allclose(latest.frame.glove_angles_rad, glove.angles_rad(7 / RATE_HZ), rtol=0, atol=1e-12)
    source.close()


def test_jsonl_errors_are_counted_with_the_reason() -> None:
    read_fd, write_fd = os.pipe()
    source = ManusJsonlSource(os.fdopen(read_fd, "rb"))
    with os.fdopen(write_fd, "wb") as pipe:
        pipe.write(b'{"side": "Right", "ergonomics": {"ThumbMCPSpread": 1}}\n')
    assert wait_until(lambda: source.status == "disconnected", 10.0)
    assert source.malformed == 1 and "line 1: ergonomics lacks ThumbMCPStretch" in source.last_error


def test_glove_sim_tcp_server_to_jsonl_source() -> None:
    from respilot.cli.glove_sim import build_live_source, main
    from respilot.transport.session import free_tcp_port

    port = free_tcp_port()
    argv = ["--format", "jsonl", "--tcp-port", str(port), "--rate", str(RATE_HZ), "--duration", "1.0", "--side", "left"]
    argv += ["--seed", "9", "--malformed-every", "10", "--disconnect-after", "30", "--wait", "20"]
    codes: list[int] = []
    server = threading.Thread(target=lambda: codes.append(main(argv)), daemon=True)
    server.start()
    args = argparse.Namespace(
        source="manus-jsonl", glove_stream=f"tcp://127.0.0.1:{port}", manus_settings=None, side="left", stall_timeout=0.1
    )
    deadline = time.monotonic() + 20.0
    while True:  # the server thread may not listen yet
        try:
            source = build_live_source(args, None)
            break
        except ConfigError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.02)
    try:
        assert wait_until(lambda: source.status == "disconnected", 20.0), source.status
        server.join(10.0)
        assert codes == [0]
        assert source.received == 30 and source.malformed == 3 + 1  # every 10th, then the half line
        latest = source.latest
        assert latest is not None and latest.seq == 29
        expected = SimulatedGlove(side="left", seed=9).angles_rad(29 / RATE_HZ)
        assert latest.frame.glove_angles_rad is not None
        np.testing.assert_allclose(latest.frame.glove_angles_rad, expected, rtol=0, atol=1e-12)
    finally:
        source.close()


def test_live_source_options() -> None:
    from respilot.cli.glove_sim import build_live_source

    args = argparse.Namespace(source="manus-jsonl", glove_stream=None, manus_settings=None, side="right", stall_timeout=0.1)
    with pytest.raises(ConfigError, match="needs --glove-stream"):
        build_live_source(args, None)
    with pytest.raises(ConfigError, match="a glove stream address looks like tcp://127.0.0.1:7000"):
        build_live_source(argparse.Namespace(**{**vars(args), "glove_stream": "tcp://nohost"}), None)
    with pytest.raises(ConfigError, match="unknown live source 'camera'"):
        build_live_source(argparse.Namespace(source="camera"), None)


# -- the live buffer ------------------------------------------------------------------------------------


def _frame(t_s: float) -> HandFrame:
    return HandFrame(t_s, np.full(20, 0.1))


def test_the_frame_with_the_highest_seq_is_kept() -> None:
    now = [0.0]
    source = LiveFrameSource(stall_timeout_s=0.5, keep=10, clock=lambda: now[0], reorder_window=100)
    assert source.status == "waiting" and source.poll(0.0) is None

    def offer(seq: int, t_s: float, stream: object = "a") -> bool:
        return source._offer(ReceivedFrame(_frame(t_s), seq, math.nan, math.nan), t_s, stream=stream)

    assert offer(10, 1.0) and not offer(8, 1.1) and not offer(10, 1.2) and offer(11, 1.3)
    latest = source.latest
    assert latest is not None and latest.seq == 11 and source.poll(0.0) is latest.frame
    assert source.stale == 2 and source.received == 4
    assert offer(3, 1.4, stream="b")  # another publisher: starts afresh
    assert offer(500, 1.5, stream="b") and offer(2, 1.6, stream="b")  # 2 < 500 - 100: a restarted sender
    assert [r.seq for r in source.history] == [10, 11, 3, 500, 2]
    assert source.origin_of(1.3) is not None and source.origin_of(1.1) is None
    now[0] = 1.7
    assert source.status == "live"
    now[0] = 2.2
    assert source.status == "stalled"
    source._disconnect("end of stream")
    assert source.status == "disconnected" and source.disconnect_reason == "end of stream"
    assert offer(3, 2.3, stream="b") and source.status == "live"  # a new frame: live again
    assert source.counters() == {"received": 8, "malformed": 0, "stale": 2, "callback_errors": 0}
    with pytest.raises(InvalidInputError, match="stall_timeout_s must be positive"):
        LiveFrameSource(stall_timeout_s=0.0)


def test_loop_runner_on_a_glove_stream(allegro: Any) -> None:
    from respilot.factory import build_pipeline
    from respilot.pipeline.controller import Controller
    from respilot.pipeline.loop import LoopRunner
    from respilot.pipeline.sinks import InMemorySink
    from respilot.retarget.hkvm import HKVMRetargeter

    read_fd, write_fd = os.pipe()
    source = ManusJsonlSource(os.fdopen(read_fd, "rb"))
    with os.fdopen(write_fd, "wb") as pipe:
        pipe.writelines(_lines(SimulatedGlove(seed=6), [0, 1, 2, 3]))
    assert wait_until(lambda: source.status == "disconnected", 10.0) and source.received == 4
    sink = InMemorySink()
    stats = LoopRunner(Controller(allegro), build_pipeline(HKVMRetargeter(allegro)), source, sink).run(
        max_ticks=3, realtime=False
    )
    assert stats.frames == 1 and stats.error_count == 0 and len(sink.commands) == 3
    assert np.isfinite(sink.commands[-1].q).all()


def test_glove_options_and_the_command_line() -> None:
    from respilot.cli.glove_sim import add_glove_options, glove_settings, register, run

    parser = argparse.ArgumentParser()
    parser.add_argument("--side", default="left")
    add_glove_options(parser)
    args = parser.parse_args(["--manus-topic", "manus_glove_1"])
    assert (args.manus_topic, args.manus_domain_id, args.manus_type_hash, args.glove_stream) == ("manus_glove_1", 0, None, None)
    assert glove_settings(args).side == "left"
    commands = argparse.ArgumentParser().add_subparsers(dest="command")
    register(commands)
    sim = commands.choices["glove-sim"]
    for argv, message in (
        (["--rate", "0"], "--rate must be in"),
        (["--duration", "-1"], "--duration must be positive"),
        (["--format", "ros2", "--tcp-port", "7000"], "--tcp-port serves JSON lines"),
        (["--disconnect-after", "0"], "--disconnect-after must be at least 1"),
    ):
        with pytest.raises(ConfigError, match=message):
            run(sim.parse_args(argv))
