"""respilot.transport on one side: message schemas and their refusals, key expressions, session options,
the JointState CDR and the rmw_zenoh attachment. Zenoh between two processes: tests/test_transport_live.py.
"""

from __future__ import annotations

import math
from typing import Any

import msgspec
import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from respilot.errors import InvalidInputError  # noqa: E402
from respilot.frames import HandFrame  # noqa: E402
from respilot.hands.human import HumanHand  # noqa: E402
from respilot.io.toggle_events import ToggleEvent  # noqa: E402
from respilot.optim.report import Status  # noqa: E402
from respilot.pipeline.controller import Command  # noqa: E402
from respilot.transport import keys, messages, ros2  # noqa: E402
from respilot.transport.messages import CommandMessage, HandFrameMessage, StatusMessage, ToggleMessage  # noqa: E402
from respilot.transport.session import SessionOptions, loopback_options  # noqa: E402

ROBOT = "testbot"
KEY = keys.hand_frame_key(ROBOT)
JOINTS = tuple(f"joint_{i}" for i in range(16))


def _frames(n: int) -> list[HandFrame]:
    """Deterministic frames with angles and keypoints (both processes build the same ones)."""
    human = HumanHand()
    t = np.arange(n) / 120.0
    angles = 0.3 + 0.2 * np.sin(2 * np.pi * 0.5 * t)[:, None] * np.linspace(0.2, 1.0, 20)[None, :]
    points = human.keypoints(angles)
    return [HandFrame(float(t[i]), angles[i], points[i]) for i in range(n)]


def _command(k: int) -> Command:
    q = np.linspace(-0.1, 0.4, len(JOINTS)) + 0.01 * k
    return Command(
        0.5 + k / 300.0, q, Status.CONVERGED if k % 2 else Status.INFEASIBLE, "" if k % 2 else "why", q, frozenset({"index"})
    )


# -- messages -------------------------------------------------------------------------------------------


def test_hand_frame_round_trip() -> None:
    frame = _frames(3)[2]
    message = messages.hand_frame_message(frame, seq=7, t_sent_s=1234.5, side="left")
    decoded = messages.decode_message(messages.encode_message(message), HandFrameMessage, KEY)
    assert decoded == message and decoded.schema == messages.SCHEMA_VERSION and decoded.side == "left"
    back = messages.to_hand_frame(decoded, key_expr=KEY)
    assert back.timestamp_s == frame.timestamp_s
    np.testing.assert_array_equal(back.glove_angles_rad, frame.glove_angles_rad)
    np.testing.assert_array_equal(back.keypoints_palm_m, frame.keypoints_palm_m)
    assert messages.to_hand_frame(decoded, timestamp_s=99.0).timestamp_s == 99.0
    angles_only = messages.hand_frame_message(HandFrame(0.0, frame.glove_angles_rad), seq=0, t_sent_s=0.0)
    assert angles_only.keypoints_m is None
    assert (
        messages.to_hand_frame(
            messages.decode_message(messages.encode_message(angles_only), HandFrameMessage, KEY)
        ).keypoints_palm_m
        is None
    )


def test_toggle_status_command_round_trip() -> None:
    event = ToggleEvent(3.25, "middle", "evdev:/dev/input/event5")
    toggle = messages.decode_message(messages.encode_message(messages.toggle_message(event)), ToggleMessage, "k")
    assert messages.to_toggle_event(toggle) == event
    status = StatusMessage(t_s=1.0, component="frame_source", status="stalled", message="no frame for 0.2 s")
    assert messages.decode_message(messages.encode_message(status), StatusMessage, "k") == status
    command = _command(4)
    message = messages.command_message(command, JOINTS, seq=3, frame_seq=11, frame_sent_s=17.5)
    decoded = messages.decode_message(messages.encode_message(message), CommandMessage, "k")
    assert (decoded.seq, decoded.frame_seq, decoded.frame_sent_s, decoded.joint_names) == (3, 11, 17.5, list(JOINTS))
    back = messages.to_command(decoded)
    np.testing.assert_array_equal(back.q, command.q)
    assert (back.time_s, back.status, back.message, back.constrained) == (
        command.time_s,
        Status.INFEASIBLE,
        "why",
        command.constrained,
    )
    assert math.isnan(messages.command_message(command, JOINTS, seq=0).frame_sent_s)


def _valid_frame_payload() -> dict[str, Any]:
    return msgspec.to_builtins(messages.hand_frame_message(_frames(1)[0], seq=0, t_sent_s=1.0))  # type: ignore[no-any-return]


@pytest.mark.parametrize(
    ("payload", "expected"),
    [
        (lambda good: msgspec.msgpack.encode({**good, "schema": 2}), "schema 2, this side speaks 1"),
        (lambda good: msgspec.msgpack.encode(good)[:-7], "truncated"),
        (lambda good: b"\xc1garbage", "malformed"),
        (lambda good: msgspec.msgpack.encode([1, 2, 3]), "not a respilot message"),
        (lambda good: msgspec.msgpack.encode({k: v for k, v in good.items() if k != "schema"}), "not a respilot message"),
        (lambda good: msgspec.msgpack.encode({k: v for k, v in good.items() if k != "t_sent_s"}), "t_sent_s"),
        (lambda good: msgspec.msgpack.encode({**good, "seq": "seven"}), "seq"),
        (lambda good: msgspec.msgpack.encode({**good, "extra": 1}), "extra"),
    ],
)
def test_bad_payloads_are_refused_with_the_key(payload: Any, expected: str) -> None:
    with pytest.raises(InvalidInputError, match=KEY) as caught:
        messages.decode_message(payload(_valid_frame_payload()), HandFrameMessage, KEY)
    assert expected in str(caught.value)


def test_bad_contents_are_refused() -> None:
    good = messages.hand_frame_message(_frames(1)[0], seq=5, t_sent_s=1.0)
    with pytest.raises(InvalidInputError, match=f"{KEY}: frame 5: .*20"):
        messages.to_hand_frame(msgspec.structs.replace(good, glove_angles_rad=[0.1] * 19), key_expr=KEY)
    with pytest.raises(InvalidInputError, match="side"):
        messages.to_hand_frame(msgspec.structs.replace(good, side="middle"), key_expr=KEY)
    with pytest.raises(InvalidInputError, match="needs glove_angles_rad"):
        messages.to_hand_frame(msgspec.structs.replace(good, glove_angles_rad=None, keypoints_m=None), key_expr=KEY)
    with pytest.raises(InvalidInputError, match="not finite"):
        messages.to_hand_frame(msgspec.structs.replace(good, t_source_s=math.inf), key_expr=KEY)
    with pytest.raises(InvalidInputError, match="non-finite"):
        messages.command_message(_command(0)._replace(q=np.full(len(JOINTS), np.nan)), JOINTS, seq=0)
    message = messages.command_message(_command(0), JOINTS, seq=0)
    with pytest.raises(InvalidInputError, match="unknown command status 'fine'"):
        messages.to_command(msgspec.structs.replace(message, status="fine"))
    with pytest.raises(InvalidInputError, match="15 joint targets for 16"):
        messages.to_command(msgspec.structs.replace(message, q=message.q[:-1]))


# -- keys, sessions -------------------------------------------------------------------------------------


def test_keys() -> None:
    assert keys.command_key("allegro") == "respilot/allegro/command"
    assert keys.joint_state_key() == f"0/joint_states/sensor_msgs::msg::dds_::JointState_/{keys.JOINT_STATE_TYPE_HASH}"
    assert keys.joint_state_key("/robot1/joint_commands/", domain_id=7, type_hash=keys.TYPE_HASH_NOT_SUPPORTED) == (
        "7/robot1/joint_commands/sensor_msgs::msg::dds_::JointState_/TypeHashNotSupported"
    )
    for robot in ("", "a/b", "a*", "a b", "$x"):
        with pytest.raises(InvalidInputError):
            keys.status_key(robot)
    with pytest.raises(InvalidInputError, match="domain id"):
        keys.joint_state_key(domain_id=300)
    with pytest.raises(InvalidInputError, match="package/msg/Type"):
        keys.dds_type_name("JointState")


def test_type_hash_is_the_definitions() -> None:
    assert ros2.typestore().hash_rihs01(keys.JOINT_STATE_TYPE) == keys.JOINT_STATE_TYPE_HASH


def test_session_options() -> None:
    from respilot.errors import ConfigError

    with pytest.raises(ConfigError, match="mode"):
        SessionOptions(mode="broker")
    with pytest.raises(ConfigError, match="endpoint"):
        SessionOptions(listen=("127.0.0.1:7447",))
    options = loopback_options(7447, listen=False)
    assert options.connect == ("tcp/127.0.0.1:7447",) and not options.multicast_scouting and not options.gossip_scouting


# -- JointState CDR -------------------------------------------------------------------------------------


def test_joint_state_cdr() -> None:
    command = _command(2)
    data = ros2.encode_joint_state(command, JOINTS, stamp_offset_s=1000.0, frame_id="hand")
    values = ros2.decode_joint_state(data)
    assert values.names == JOINTS and values.frame_id == "hand"
    np.testing.assert_array_equal(values.position_rad, command.q)
    assert values.velocity.size == 0 and values.effort.size == 0
    assert values.stamp_s == pytest.approx(1000.0 + command.time_s, abs=1e-9)
    raw = ros2.typestore().deserialize_cdr(data, keys.JOINT_STATE_TYPE)
    assert list(raw.name) == list(JOINTS) and np.array_equal(raw.position, command.q)
    assert raw.header.stamp.sec == 1000 and raw.header.stamp.nanosec == round((command.time_s % 1) * 1e9)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR little-endian encapsulation header
    with pytest.raises(InvalidInputError, match="not a CDR"):
        ros2.decode_joint_state(data[:20])
    with pytest.raises(InvalidInputError, match="non-finite"):
        ros2.encode_joint_state(command._replace(q=np.full(len(JOINTS), np.inf)), JOINTS)


def test_rmw_attachment_is_zenoh_ext_serialisation() -> None:
    from zenoh.ext import Int64, UInt8, z_serialize

    gid = bytes(range(16))
    data = ros2.rmw_attachment(42, 1_700_000_000_123_456_789, gid)
    assert data == z_serialize((Int64(42), Int64(1_700_000_000_123_456_789), tuple(UInt8(b) for b in gid))).to_bytes()
    assert ros2.parse_rmw_attachment(data) == (42, 1_700_000_000_123_456_789, gid)
    with pytest.raises(InvalidInputError, match="16 bytes"):
        ros2.rmw_attachment(1, 1, b"short")
