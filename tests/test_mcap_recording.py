"""Run recordings in MCAP: a recorded LoopRunner run reads back with mcap + mcap-ros2-support and with rosbags
(neither needs respilot's types), a process killed mid-run leaves a file readable up to its last flush, and the
HDF5 export holds every topic."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from respilot.bench.trajectory import benchmark_trajectory
from respilot.factory import build_pipeline, build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.toggles import ScriptedToggles
from respilot.pipeline import Controller, LoopRunner, RecordedFrames
from respilot.pipeline.controller import Command
from respilot.pipeline.core import PipelineResult
from respilot.recording import McapRecorder, export_hdf5, read_recording

RATE_HZ = 300.0
WAIT_S = 60.0  # a liveness bound for the child process, not a speed figure


class Recorded:
    """A recorder that also keeps what it was given, to compare the file against."""

    def __init__(self, recorder: McapRecorder) -> None:
        self.recorder = recorder
        self.commands: list[Command] = []
        self.results: list[PipelineResult] = []

    def write(self, command: Command) -> None:
        self.commands.append(command)
        self.recorder.write(command)

    def close(self) -> None:
        self.recorder.close()

    def on_result(self, result: PipelineResult) -> None:
        self.results.append(result)
        self.recorder(result)


class RecordingSource:
    """Replays frames and records each new one as it is polled, at that control time."""

    def __init__(self, frames: list[HandFrame], recorder: McapRecorder) -> None:
        self.inner = RecordedFrames(frames)
        self.recorder = recorder
        self.seen: list[HandFrame] = []

    def poll(self, now_s: float) -> HandFrame | None:
        frame = self.inner.poll(now_s)
        if frame is not None and (not self.seen or frame is not self.seen[-1]):
            self.seen.append(frame)
            self.recorder.write_frame(frame, received_s=now_s)
        return frame


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="module")
def run(hand: RobotHand, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Recorded, list[HandFrame]]:
    t, angles = benchmark_trajectory(30, seed=2)  # 0.3 s at 100 Hz
    keypoints = HumanHand().keypoints(angles)
    frames = [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]
    pipeline = build_pipeline(build_retargeter("hkvm", hand))
    fingers = pipeline.toggles.fingers
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    recorded = Recorded(McapRecorder(path, hand.joint_names, fingers))
    toggles = ScriptedToggles([(0.1, fingers[0])])
    source = RecordingSource(frames, recorded.recorder)
    runner = LoopRunner(
        Controller(hand), pipeline, source, recorded, toggles=toggles, rate_hz=RATE_HZ,
        on_result=recorded.on_result,
    )  # fmt: skip
    stats = runner.run(max_ticks=90, realtime=False)
    assert stats.error_count == 0, stats.errors
    assert len(source.seen) == len(frames)
    return path, recorded, frames


def test_mcap_ros2_decoder_reads_the_commands(run: tuple[Path, Recorded, list[HandFrame]], hand: RobotHand) -> None:
    path, recorded, _ = run
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        by_topic: dict[str, list[tuple[int, object]]] = {}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message.log_time, decoded))
            assert schema is not None and schema.encoding == "ros2msg"
    commands = by_topic["/respilot/command"]
    assert len(commands) == len(recorded.commands) == 90
    for (_, msg), command in zip(commands, recorded.commands, strict=True):
        assert list(msg.name) == list(hand.joint_names)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(msg.position, command.q)  # type: ignore[attr-defined]
    assert len(by_topic["/respilot/q_c"]) == len(recorded.results) > 0
    for (_, msg), result in zip(by_topic["/respilot/q_c"], recorded.results, strict=True):
        np.testing.assert_array_equal(msg.position, result.q_c)  # type: ignore[attr-defined]
    # R_c follows the toggle at 0.1 s: off in the first result, on in the last
    first, last = by_topic["/respilot/constraints"][0][1], by_topic["/respilot/constraints"][-1][1]
    assert list(first.active) == [False] * len(first.fingers)  # type: ignore[attr-defined]
    assert last.active[0] and last.fingers[0] == recorded.recorder.fingers[0]  # type: ignore[attr-defined]
    frame_msgs = [msg for _, msg in by_topic["/respilot/hand_frame"]]
    assert len(frame_msgs) == len(run[2])
    for msg, frame in zip(frame_msgs, run[2], strict=True):
        np.testing.assert_array_equal(np.reshape(msg.keypoints_palm_m, (21, 3)), frame.keypoints_palm_m)  # type: ignore[attr-defined]
        np.testing.assert_array_equal(msg.glove_angles_rad, frame.glove_angles_rad)  # type: ignore[attr-defined]
        assert msg.side == "right" and msg.stamp.sec * 10**9 + msg.stamp.nanosec == round(frame.timestamp_s * 1e9)  # type: ignore[attr-defined]
    times = [t for t, _ in commands]
    assert times == sorted(times)
    assert times[1] - times[0] == round(1e9 / RATE_HZ)


def test_rosbags_reads_standard_and_custom_types(run: tuple[Path, Recorded, list[HandFrame]]) -> None:
    path, recorded, _ = run
    with AnyReader([path]) as reader:
        topics = {c.topic: c for c in reader.connections}
        assert topics["/respilot/command"].msgtype == "sensor_msgs/msg/JointState"
        commands = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/respilot/command"]])]
        timings = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/respilot/timings"]])]
        statuses = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages([topics["/respilot/status"]])]
    assert len(commands) == len(recorded.commands)
    for msg, command in zip(commands, recorded.commands, strict=True):
        np.testing.assert_array_equal(msg.position, command.q)
    assert [m.total_ms for m in timings] == [r.timings.total_ms for r in recorded.results]
    pipeline_statuses = [m.status for m in statuses if m.source == "pipeline"]
    assert pipeline_statuses == [str(r.status) for r in recorded.results]
    changes = [(str(c.status), c.message) for i, c in enumerate(recorded.commands)]
    changes = [change for i, change in enumerate(changes) if i == 0 or change != changes[i - 1]]
    assert [(m.status, m.message) for m in statuses if m.source == "command"] == changes  # each change, once


def test_hdf5_export(run: tuple[Path, Recorded, list[HandFrame]], hand: RobotHand, tmp_path: Path) -> None:
    path, recorded, _ = run
    out = export_hdf5(path, tmp_path / "run.h5")
    assert not list(tmp_path.glob(".*.tmp"))
    with h5py.File(out, "r") as h5:
        assert list(h5.attrs["joint_names"]) == list(hand.joint_names)
        assert list(h5.attrs["fingers"]) == list(recorded.recorder.fingers)
        assert h5.attrs["respilot_version"] and not h5.attrs["truncated"]
        command = h5["respilot/command"]
        assert command.attrs["msgtype"] == "sensor_msgs/msg/JointState"
        np.testing.assert_array_equal(command["position"][()], np.stack([c.q for c in recorded.commands]))
        np.testing.assert_allclose(command["t"][()], [c.time_s for c in recorded.commands], atol=1e-9)
        assert command["log_time_ns"][0] == h5.attrs["origin_ns"] == recorded.recorder.origin_ns
        assert [n.decode() for n in command["name"][()]] == list(hand.joint_names)
        np.testing.assert_array_equal(h5["respilot/q_d"]["position"][()], np.stack([r.q_d for r in recorded.results]))
        active = h5["respilot/constraints"]["active"][()]
        assert active.shape == (len(recorded.results), len(recorded.recorder.fingers)) and active.dtype == bool
        assert h5["respilot/hand_frame"]["keypoints_palm_m"].shape == (30, 63)
        np.testing.assert_array_equal(
            h5["respilot/timings"]["constraint_ms"][()], [r.timings.constraint_ms for r in recorded.results]
        )
        assert "respilot/q_sim" not in h5  # nothing was simulated


def test_sim_state_and_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "sim.mcap"
    with McapRecorder(path, ("a", "b"), ("index",)) as recorder:
        recorder.write_sim_state(0.5, np.array([0.1, 0.2]))
        with pytest.raises(ValueError, match="shape"):
            recorder.write_sim_state(0.6, np.array([0.1, 0.2, 0.3]))
        with pytest.raises(ValueError, match="non-finite"):
            recorder.write_sim_state(0.6, np.array([np.nan, 0.2]))
    recording = read_recording(path)
    assert not recording.truncated
    [message] = recording.messages
    assert message.topic == "/respilot/q_sim" and message.log_time_ns == recorder.origin_ns + 500_000_000
    np.testing.assert_array_equal(message.msg.position, [0.1, 0.2])


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from respilot.optim.report import Status
    from respilot.pipeline.controller import Command
    from respilot.recording import McapRecorder

    recorder = McapRecorder(sys.argv[1], ("j0", "j1"), ("index",), flush_period_s=0.5)
    print("ready", flush=True)
    start = time.monotonic()
    k = 0
    while True:
        t_s = time.monotonic() - start
        recorder.write(Command(t_s, np.array([float(k), t_s]), Status.CONVERGED, ""))
        print(k, recorder.origin_ns + round(t_s * 1e9), flush=True)  # written: the parent's ground truth
        k += 1
        time.sleep(0.005)
    """
)


def test_killed_recording_is_readable_up_to_its_last_flush(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None
        deadline = time.monotonic() + WAIT_S
        while child.stdout.readline().strip() != "ready":
            assert time.monotonic() < deadline and child.poll() is None, "the child did not start"
        time.sleep(2.5)
        killed_ns = time.time_ns()
        child.kill()  # SIGKILL: no close(), no summary
        written = [tuple(int(x) for x in line.split()) for line in child.communicate(timeout=WAIT_S)[0].splitlines()]
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=WAIT_S)
    older = [(k, log_ns) for k, log_ns in written if log_ns < killed_ns - 1_000_000_000]
    assert len(older) > 10, "the child wrote too little to test anything"

    # mcap's own reader, non-strictly: a stream without summary or closing magic, read up to the cut
    decoded: dict[int, tuple[int, list[float]]] = {}
    factory = DecoderFactory()
    schemas: dict[int, object] = {}
    decoders: dict[int, object] = {}
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                name = type(record).__name__
                if name == "Schema":
                    schemas[record.id] = record  # type: ignore[attr-defined]
                elif name == "Channel":
                    if record.topic == "/respilot/command":  # type: ignore[attr-defined]
                        decoders[record.id] = factory.decoder_for("cdr", schemas[record.schema_id])  # type: ignore[attr-defined, arg-type]
                elif name == "Message" and record.channel_id in decoders:  # type: ignore[attr-defined]
                    msg = decoders[record.channel_id](record.data)  # type: ignore[attr-defined, operator]
                    decoded[int(msg.position[0])] = (record.log_time, list(msg.position))  # type: ignore[attr-defined]
        except Exception as error:  # the cut: a record the kill left incomplete, or the missing end
            assert type(error).__name__ in ("EndOfFile", "error", "ZstdError", "ValueError"), error
    for k, log_ns in older:
        assert k in decoded, f"message {k}, {(killed_ns - log_ns) * 1e-9:.2f} s older than the kill, is missing"
        assert decoded[k][0] == log_ns
    # respilot's reader agrees and says the file was cut short
    recording = read_recording(path)
    assert recording.truncated
    assert [int(m.msg.position[0]) for m in recording.messages if m.topic == "/respilot/command"] == sorted(decoded)
    assert sorted(decoded) == list(range(len(decoded)))
    with h5py.File(export_hdf5(path, tmp_path / "killed.h5"), "r") as h5:
        assert h5.attrs["truncated"]
        np.testing.assert_array_equal(h5["respilot/command"]["position"][:, 0], sorted(decoded))


def test_teleop_records_mcap_that_standard_tools_read_and_export_writes_hdf5(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    import h5py
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from respilot.bench.trajectory import benchmark_trajectory
    from respilot.cli import main
    from respilot.hands.human import HumanHand
    from respilot.pipeline import load_command_recording

    t, angles = benchmark_trajectory(60, seed=3)
    recording = tmp_path / "session.npz"
    np.savez(recording, t=t, glove_angles=angles, keypoints=HumanHand().keypoints(angles))
    out, mcap_path = tmp_path / "commands.npz", tmp_path / "run.mcap"
    args = ["teleop", "--recording", recording, "--out", out, "--mcap", mcap_path, "--toggle", "0.2:index"]
    assert main([str(a) for a in args]) == 0
    assert f"and {mcap_path}" in capsys.readouterr().out
    commands = load_command_recording(out)
    with mcap_path.open("rb") as file:  # the mcap library and its ROS 2 decoder, no respilot
        decoded = [
            (channel.topic, message)
            for _, channel, _, message in make_reader(file, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        ]
    positions = np.array([m.position for topic, m in decoded if topic == "/respilot/command"])
    assert positions.shape == commands.q.shape and np.allclose(positions, commands.q)
    frames = [m for topic, m in decoded if topic == "/respilot/hand_frame"]
    assert len(frames) == 60 and len(frames[0].glove_angles_rad) == 20
    active = [list(m.active) for topic, m in decoded if topic == "/respilot/constraints"]
    assert active[0] == [False, False, False] and active[-1] == [True, False, False]
    h5 = tmp_path / "run.h5"
    assert main(["export", str(mcap_path), "--out", str(h5)]) == 0
    with h5py.File(h5, "r") as file:
        assert np.allclose(file["respilot/command/position"][()], commands.q)
        assert len(file["respilot/hand_frame/glove_angles_rad"]) == 60
        assert [str(n.decode() if isinstance(n, bytes) else n) for n in file.attrs["joint_names"]] == list(commands.joint_names)
