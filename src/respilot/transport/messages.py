"""The messages respilot sends over Zenoh: versioned msgspec structs, msgpack on the wire.

Where this sits: a glove or tracker encodes a :class:`HandFrameMessage` and publishes it; the retargeting
host decodes it into a :class:`~respilot.frames.HandFrame` (:mod:`respilot.transport.sources`), runs the
pipeline and publishes a :class:`CommandMessage` (:mod:`respilot.transport.sinks`). Toggle presses and
component status travel the same way.

Every message is a msgpack map whose ``schema`` field is :data:`SCHEMA_VERSION`. :func:`decode_message`
reads that field first and refuses a peer on another version, so two builds never silently misread each
other; a payload that is not msgpack, is cut short, lacks a field or has one of the wrong type is refused
too. Each refusal is an :class:`~respilot.errors.InvalidInputError` naming the key expression and what was
wrong. Clocks: ``t_sent_s`` and ``frame_sent_s`` are the sender's ``time.time()`` (the system wall clock,
shared by every process of a machine); ``t_source_s`` is the device's own sample time.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import msgspec
import numpy as np

from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.io.toggle_events import ToggleEvent
from respilot.optim.report import Status
from respilot.pipeline.controller import Command

__all__ = [
    "SCHEMA_VERSION",
    "CommandMessage",
    "HandFrameMessage",
    "StatusMessage",
    "ToggleMessage",
    "command_message",
    "decode_message",
    "encode_message",
    "hand_frame_message",
    "to_command",
    "to_hand_frame",
    "to_toggle_event",
    "toggle_message",
]

SCHEMA_VERSION = 1
"""The wire schema these structs describe; a peer on another version is refused."""


class _Message(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    schema: int = SCHEMA_VERSION


class HandFrameMessage(_Message, frozen=True, kw_only=True):
    """One operator sample.

    Attributes:
        t_source_s: the device's own time of the sample [s].
        t_sent_s: the sender's ``time.time()`` when it published [s].
        glove_angles_rad: the 20 glove angles [rad] (:data:`respilot.glove.GLOVE_CHANNELS` order), or None.
        keypoints_m: the 21 keypoints [m], canonical palm frame, MediaPipe order, as 21 rows of 3, or None.
        side: ``right`` or ``left``: which hand (a left hand's keypoints are already mirrored).
        seq: the sender's running count of frames.
    """

    t_source_s: float
    t_sent_s: float
    glove_angles_rad: list[float] | None = None
    keypoints_m: list[list[float]] | None = None
    side: str = "right"
    seq: int = 0


class ToggleMessage(_Message, frozen=True, kw_only=True):
    """One toggle press: ``t_s`` on the sender's clock, the ``finger`` and what pressed it (``source``)."""

    t_s: float
    finger: str
    source: str = "remote"


class CommandMessage(_Message, frozen=True, kw_only=True):
    """One joint command.

    Attributes:
        t_s: control-clock time of the tick [s].
        q: joint targets [rad] in ``joint_names`` order.
        joint_names: the hand's joint order.
        status, message: the command's :class:`~respilot.optim.report.Status` value and why.
        constrained: the fingers in R_c, sorted.
        seq: the sink's running count of commands.
        frame_seq: ``seq`` of the hand frame behind this command (-1 when unknown).
        frame_sent_s: ``t_sent_s`` of that frame, echoed back so its sender can time the round trip (NaN when unknown).
    """

    t_s: float
    q: list[float]
    joint_names: list[str]
    status: str
    message: str = ""
    constrained: list[str] = msgspec.field(default_factory=list)
    seq: int = 0
    frame_seq: int = -1
    frame_sent_s: float = math.nan


class StatusMessage(_Message, frozen=True, kw_only=True):
    """A component's state: ``t_s`` (sender's ``time.time()``), ``component`` (``frame_source``, ...), ``status``, ``message``."""

    t_s: float
    component: str
    status: str
    message: str = ""


class _Envelope(msgspec.Struct):
    schema: int


M = TypeVar("M", HandFrameMessage, ToggleMessage, CommandMessage, StatusMessage)

_ENCODER = msgspec.msgpack.Encoder()
_ENVELOPE = msgspec.msgpack.Decoder(_Envelope)
_DECODERS: dict[type, msgspec.msgpack.Decoder[Any]] = {
    kind: msgspec.msgpack.Decoder(kind) for kind in (HandFrameMessage, ToggleMessage, CommandMessage, StatusMessage)
}


def encode_message(message: HandFrameMessage | ToggleMessage | CommandMessage | StatusMessage) -> bytes:
    """The msgpack bytes of ``message``."""
    return _ENCODER.encode(message)


def decode_message(payload: bytes | bytearray | memoryview, kind: type[M], key_expr: str) -> M:
    """Decode a ``kind`` received on ``key_expr``; raises InvalidInputError naming the key and the fault."""
    data = bytes(payload)
    try:
        envelope = _ENVELOPE.decode(data)
    except msgspec.ValidationError as error:
        raise InvalidInputError(f"{key_expr}: not a respilot message ({error}; {len(data)} bytes)") from None
    except msgspec.DecodeError as error:
        raise InvalidInputError(f"{key_expr}: malformed or truncated msgpack payload ({error}; {len(data)} bytes)") from None
    if envelope.schema != SCHEMA_VERSION:
        raise InvalidInputError(
            f"{key_expr}: the peer speaks respilot message schema {envelope.schema}, this side speaks {SCHEMA_VERSION}; "
            "run the same respilot version on both ends"
        )
    try:
        return _DECODERS[kind].decode(data)
    except (msgspec.ValidationError, msgspec.DecodeError) as error:
        raise InvalidInputError(f"{key_expr}: bad {kind.__name__}: {error}") from None


def _finite(value: float, what: str, key_expr: str) -> float:
    if not math.isfinite(value):
        raise InvalidInputError(f"{key_expr}: {what} is {value} (not finite)")
    return float(value)


def hand_frame_message(frame: HandFrame, *, seq: int, t_sent_s: float, side: str = "right") -> HandFrameMessage:
    """The message for ``frame`` (its ``timestamp_s`` becomes ``t_source_s``)."""
    angles = None if frame.glove_angles_rad is None else frame.glove_angles_rad.tolist()
    points = None if frame.keypoints_palm_m is None else frame.keypoints_palm_m.tolist()
    return HandFrameMessage(
        t_source_s=float(frame.timestamp_s),
        t_sent_s=float(t_sent_s),
        glove_angles_rad=angles,
        keypoints_m=points,
        side=side,
        seq=int(seq),
    )


def to_hand_frame(message: HandFrameMessage, *, key_expr: str = "hand_frame", timestamp_s: float | None = None) -> HandFrame:
    """The :class:`HandFrame` of ``message``, stamped ``timestamp_s`` (default: ``t_source_s``); validated as any frame is."""
    if message.side not in ("right", "left"):
        raise InvalidInputError(f"{key_expr}: side must be 'right' or 'left', got {message.side!r}")
    stamp = _finite(message.t_source_s if timestamp_s is None else timestamp_s, "the frame time", key_expr)
    try:
        angles = None if message.glove_angles_rad is None else np.array(message.glove_angles_rad, dtype=np.float64)
        points = None if message.keypoints_m is None else np.array(message.keypoints_m, dtype=np.float64)
        return HandFrame(stamp, angles, points)
    except (InvalidInputError, ValueError) as error:
        raise InvalidInputError(f"{key_expr}: frame {message.seq}: {error}") from None


def toggle_message(event: ToggleEvent) -> ToggleMessage:
    return ToggleMessage(t_s=float(event.timestamp_s), finger=event.finger, source=event.source)


def to_toggle_event(message: ToggleMessage, *, key_expr: str = "toggle", timestamp_s: float | None = None) -> ToggleEvent:
    """The :class:`ToggleEvent` of ``message``, stamped ``timestamp_s`` (default: its ``t_s``)."""
    stamp = _finite(message.t_s if timestamp_s is None else timestamp_s, "the toggle time", key_expr)
    if not message.finger:
        raise InvalidInputError(f"{key_expr}: a toggle needs a finger")
    return ToggleEvent(stamp, message.finger, message.source)


def command_message(
    command: Command, joint_names: tuple[str, ...] | list[str], *, seq: int, frame_seq: int = -1, frame_sent_s: float = math.nan
) -> CommandMessage:
    """The message for ``command`` (``q_c`` stays on this side)."""
    q = np.asarray(command.q, dtype=np.float64)
    if q.shape != (len(joint_names),):
        raise InvalidInputError(f"command has shape {q.shape}, but the hand has {len(joint_names)} joints")
    if not np.isfinite(q).all():
        raise InvalidInputError(f"refusing a non-finite command at t={command.time_s}")
    return CommandMessage(
        t_s=float(command.time_s),
        q=q.tolist(),
        joint_names=list(joint_names),
        status=str(command.status),
        message=command.message,
        constrained=sorted(command.constrained),
        seq=int(seq),
        frame_seq=int(frame_seq),
        frame_sent_s=float(frame_sent_s),
    )


def to_command(message: CommandMessage, *, key_expr: str = "command") -> Command:
    """The :class:`Command` of ``message`` (``q_c`` None: it is not sent)."""
    if len(message.q) != len(message.joint_names):
        raise InvalidInputError(f"{key_expr}: {len(message.q)} joint targets for {len(message.joint_names)} joint names")
    q = np.array(message.q, dtype=np.float64)
    if not np.isfinite(q).all():
        raise InvalidInputError(f"{key_expr}: command {message.seq} has non-finite joint targets")
    try:
        status = Status(message.status)
    except ValueError:
        known = ", ".join(s.value for s in Status)
        raise InvalidInputError(f"{key_expr}: unknown command status {message.status!r}; known: {known}") from None
    return Command(
        _finite(message.t_s, "the command time", key_expr), q, status, message.message, None, frozenset(message.constrained)
    )
