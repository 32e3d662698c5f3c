"""The whole live chain on loopback, as a lab would run it: a simulated Manus glove publishing its ROS 2 message at
120 Hz in one process -> ``respilot teleop --source manus-ros2`` (Res-GP, a constraint toggled over the transport)
-> the simulated hand, recorded as MCAP and read back with tools that are not respilot (rosbags, mcap-ros2)."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from respilot.cli import main
from tests.waiting import wait_until

pytest.importorskip("zenoh")
pytest.importorskip("mujoco")

DURATION_S = 4.0


def _glove_sim(endpoint: str) -> subprocess.Popen[str]:
    """The glove listens on ``endpoint``; it publishes once teleop subscribes, for longer than teleop runs."""
    argv = ["glove-sim", "--format", "ros2", "--rate", "120", "--duration", "60"]
    argv += ["--listen", endpoint, "--no-multicast", "--wait", "120"]
    code = f"import sys; from respilot.cli import main; sys.exit(main({argv!r}))"
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _listening(port: int) -> bool:
    with socket.socket() as probe:
        return probe.connect_ex(("127.0.0.1", port)) == 0


def _press_index_after(endpoint: str, delay_s: float, stop: threading.Event) -> None:
    """A pedal box on the network: one index press ``delay_s`` after teleop reports its glove frames live."""
    from respilot.io.toggles import ToggleEvent
    from respilot.transport.keys import status_key
    from respilot.transport.messages import StatusMessage, decode_message
    from respilot.transport.session import SessionOptions, open_session
    from respilot.transport.sinks import ZenohTogglePublisher

    session = open_session(SessionOptions(connect=(endpoint,), multicast_scouting=False, gossip_scouting=False))
    try:
        seen = threading.Event()

        def on_status(sample: object) -> None:
            message = decode_message(sample.payload.to_bytes(), StatusMessage, "status")  # type: ignore[attr-defined]
            if (message.component, message.status) == ("frame_source", "live"):
                seen.set()

        subscriber = session.declare_subscriber(status_key("allegro_right"), on_status)
        if seen.wait(60.0) and not stop.wait(delay_s):
            ZenohTogglePublisher(session, "allegro_right").publish(ToggleEvent(time.time(), "index", "pedal-box"))
        subscriber.undeclare()
    finally:
        session.close()


def test_a_simulated_glove_drives_the_simulated_hand_over_zenoh(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    from respilot.transport.session import free_tcp_port

    calibration = tmp_path / "op.json"
    assert main(["calibrate", "--synthetic", "--out", str(calibration), "--quiet"]) == 0
    glove_port, endpoint = free_tcp_port(), f"tcp/127.0.0.1:{free_tcp_port()}"
    glove = _glove_sim(f"tcp/127.0.0.1:{glove_port}")
    assert wait_until(lambda: _listening(glove_port), 120.0), "the glove process did not start"  # a loaded machine is slow
    stop = threading.Event()
    pedal = threading.Thread(target=_press_index_after, args=(endpoint, 1.5, stop), daemon=True)
    pedal.start()
    out, mcap = tmp_path / "run.npz", tmp_path / "run.mcap"
    argv = ["teleop", "--source", "manus-ros2", "--listen", endpoint, "--connect", f"tcp/127.0.0.1:{glove_port}"]
    argv += ["--no-multicast", "--duration", str(DURATION_S)]
    argv += ["--method", "resgp", "--calibration", str(calibration), "--sim", "rot_v", "--worker", "thread"]
    argv += ["--out", str(out), "--mcap", str(mcap)]
    try:
        code = main(argv)
        still_publishing = glove.poll() is None
    finally:
        stop.set()
        glove.kill()
        _, glove_err = glove.communicate(timeout=60)
        pedal.join(10.0)
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert still_publishing, glove_err
    assert "rot_v: score" in captured.out

    # rosbags, with the schemas the file carries
    with AnyReader([mcap]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert topics["/respilot/q_sim"].msgtype == "sensor_msgs/msg/JointState"

        def messages(topic: str) -> list[object]:
            return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics[topic]])]

        frames, q_sim, commands = messages("/respilot/hand_frame"), messages("/respilot/q_sim"), messages("/respilot/command")
        constraints = messages("/respilot/constraints")
    # the glove's 120 Hz reached the loop while both ran (building the scene delays the loop's start), and every
    # control tick drove the hand
    stamps = np.array([m.stamp.sec + 1e-9 * m.stamp.nanosec for m in frames])  # type: ignore[attr-defined]
    assert len(frames) > 100 and abs(np.median(np.diff(stamps)) - 1 / 120) < 0.2 / 120
    assert len(q_sim) == len(commands) >= 300 * DURATION_S
    positions = np.array([m.position for m in q_sim])  # type: ignore[attr-defined]
    assert np.isfinite(positions).all() and np.ptp(positions, axis=0).max() > 0.05  # the simulated fingers moved
    assert all(len(m.keypoints_palm_m) == 63 for m in frames)  # type: ignore[attr-defined]  # keypoints from the skeleton
    # the press over the network engaged the index constraint for the rest of the run
    active = [tuple(f for f, on in zip(m.fingers, m.active, strict=True) if on) for m in constraints]  # type: ignore[attr-defined]
    assert active[0] == () and active[-1] == ("index",)
    assert "frame_source: live" in captured.err  # told on the terminal too (and over Zenoh: the pedal waited for it)

    # mcap + mcap-ros2-support: the same messages, decoded from the embedded ros2msg schemas
    with open(mcap, "rb") as stream:
        decoded = make_reader(stream, decoder_factories=[DecoderFactory()])
        counts: dict[str, int] = {}
        for _, channel, _, _ in decoded.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts["/respilot/hand_frame"] == len(frames) and counts["/respilot/q_sim"] == len(q_sim)
