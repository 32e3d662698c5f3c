"""Two processes on loopback: ``respilot replay`` publishes a recording over Zenoh, ``respilot teleop --source zenoh``
retargets it live (and drives the simulated hand with ``--sim``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.cli import main
from respilot.hands.human import HumanHand
from respilot.pipeline import load_command_recording

pytest.importorskip("zenoh")


def _replay(recording: Path, endpoint: str) -> subprocess.Popen[str]:
    code = (
        "import sys; from respilot.cli import main; "
        f"sys.exit(main(['replay', {str(recording)!r}, '--connect', {endpoint!r}, '--no-multicast', '--wait', '20']))"
    )
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sim", [False, True])
def test_teleop_from_a_replay_over_zenoh(tmp_path: Path, capsys: pytest.CaptureFixture[str], sim: bool) -> None:
    from respilot.transport.session import free_tcp_port

    t, angles = benchmark_trajectory(150, seed=5)  # 1.5 s at 100 Hz
    recording = tmp_path / "session.npz"
    np.savez(recording, t=t, glove_angles=angles, keypoints=HumanHand().keypoints(angles))
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    publisher = _replay(recording, endpoint)
    out = tmp_path / "run.npz"
    argv = ["teleop", "--source", "zenoh", "--listen", endpoint, "--no-multicast", "--duration", "6", "--worker", "thread"]
    argv += ["--out", str(out), "--mcap", str(tmp_path / "run.mcap")]
    argv += ["--sim", "rot_v"] if sim else ["--publish", "--joint-state-topic", "joint_states"]
    from respilot.transport.keys import command_key, joint_state_key
    from respilot.transport.ros2 import decode_joint_state
    from respilot.transport.session import SessionOptions, open_session

    listener = open_session(SessionOptions(connect=(endpoint,), multicast_scouting=False, gossip_scouting=False))
    received: dict[str, list[bytes]] = {"command": [], "joint_state": []}
    tokens: list[str] = []
    subscribers = [
        listener.liveliness().declare_subscriber("@ros2_lv/0/**", lambda s: tokens.append(str(s.key_expr))),
        listener.declare_subscriber(command_key("allegro_right"), lambda s: received["command"].append(s.payload.to_bytes())),
        listener.declare_subscriber(
            joint_state_key("joint_states"), lambda s: received["joint_state"].append(s.payload.to_bytes())
        ),
    ]
    try:
        code = main(argv)
        replay_out, replay_err = publisher.communicate(timeout=60)
    finally:
        publisher.kill()
        for subscriber in subscribers:
            subscriber.undeclare()
        listener.close()
    assert publisher.returncode == 0, replay_err
    assert code == 0 and "published 150 frames" in replay_out
    captured = capsys.readouterr()
    stdout = captured.out
    commands = load_command_recording(out)
    if sim:
        assert 6 * 300 <= len(commands.t) <= 6 * 300 + 2  # 6 s at 300 Hz on the fixed grid (the last frame gets its tick)
    else:  # the responsive loop: the grid plus a tick as each result arrives, spanning the 6 s
        assert len(commands.t) > 300 and commands.t[-1] - commands.t[0] > 5.5
        assert np.all(np.diff(commands.t) > 0)
    # frames arrived (the loop took them: not stale throughout) and the commands moved with them
    assert (commands.status == "converged").sum() > 100
    assert np.ptp(commands.q, axis=0).max() > 0.1
    if sim:
        from respilot.sim.record import load_sim_record

        record = load_sim_record(out)
        assert record.task == "rot_v" and np.isfinite(record.q_sim).all() and "rot_v: score" in stdout
    else:
        assert "frames received (0 malformed)" in stdout
        # a third process's view of the published commands: respilot's and the ROS 2 JointState on rmw_zenoh's key
        assert len(received["command"]) > 1000 and len(received["joint_state"]) > 1000
        state = decode_joint_state(received["joint_state"][-1])
        assert state.names == tuple(commands.joint_names) and np.allclose(state.position_rad, commands.q[-1])
        # the ROS 2 graph learns of node /respilot publishing /joint_states (rmw_zenoh's liveliness tokens)
        from respilot.transport.keys import JOINT_STATE_TYPE_HASH
        from respilot.transport.ros2_graph import parse_token

        entities = [parse_token(token) for token in tokens]
        assert {(e.kind, e.node_name) for e in entities} >= {("NN", "respilot"), ("MP", "respilot")}
        publisher = next(e for e in entities if e.kind == "MP")
        assert publisher.topic == "/joint_states" and publisher.type_name == "sensor_msgs::msg::dds_::JointState_"
        assert publisher.type_hash == JOINT_STATE_TYPE_HASH
        # the glove went away after 1.5 s: the source is reported stalled, the command held (stale) from then on
        err = captured.err
        assert "frame_source: live" in err and "frame_source: stalled" in err and "command: stale" in err
        stale = np.flatnonzero(commands.status == "stale")
        last_moving = int(np.flatnonzero(commands.status == "converged")[-1])
        assert stale[-1] == len(commands.t) - 1 and np.all(
            stale[stale > last_moving] == np.arange(last_moving + 1, len(commands.t))
        )
        np.testing.assert_array_equal(
            commands.q[last_moving + 1 :],
            np.repeat(commands.q[last_moving : last_moving + 1], len(commands.t) - last_moving - 1, axis=0),
        )
        # and the MCAP recording says so too, read without respilot
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        with open(tmp_path / "run.mcap", "rb") as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            changes = [(m.source, m.status) for _, _, _, m in reader.iter_decoded_messages(topics=["/respilot/status"])]
        assert ("frame_source", "stalled") in changes and ("command", "stale") in changes


def test_teleop_source_zenoh_needs_a_duration_and_no_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.npz"
    assert main(["teleop", "--source", "zenoh", "--out", str(out)]) == 2
    assert "--source zenoh needs --duration SECONDS" in capsys.readouterr().err
    assert main(["teleop", "--source", "zenoh", "--duration", "1", "--recording", str(out), "--out", str(out)]) == 2
    assert "--source zenoh reads frames live: drop --recording" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(
    ("command", "says"),
    [
        (["track"], "--camera N | --video FILE"),
        (["replay"], "at the recording's own timing"),
        (["export"], "HDF5"),
        (["calibrate"], "--source {zenoh,manus-ros2,manus-jsonl}"),
        (["glove-sim"], "--format {ros2,jsonl,respilot}"),
        (["calibration-operator"], "--speed"),
        (["teleop"], "--source {recording,zenoh,manus-ros2,manus-jsonl}"),
    ],
)
def test_the_live_commands_answer_help(command: list[str], says: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main([*command, "--help"])
    assert done.value.code == 0
    assert says in " ".join(capsys.readouterr().out.split())
