"""A command as a ROS 2 ``sensor_msgs/msg/JointState`` in CDR, and the attachment rmw_zenoh expects with it.

Where this sits: :class:`~respilot.transport.sinks.ZenohCommandSink` publishes each command both as a
:class:`~respilot.transport.messages.CommandMessage` and, when asked, as a JointState on the key a ROS 2
node on rmw_zenoh subscribes to (:func:`respilot.transport.keys.joint_state_key`), so a ROS 2 robot driver
reads the commands with no bridge. Serialisation is rosbags' (``serialize_cdr``: little-endian CDR with its
4-byte encapsulation header, the bytes a ROS 2 type support produces). The header stamp is the command's
time plus an offset (``stamp_offset_s``: 0 keeps the control clock; ``time.time() - time.monotonic()``
turns a monotonic control clock into epoch time); positions are ``q`` [rad], velocity and effort are empty.

rmw_zenoh (Jazzy and newer) drops a sample without an attachment; :func:`rmw_attachment` builds it the way
rmw_zenoh does with zenoh-ext serialisation: the sequence number (int64), the source timestamp [ns since
the epoch] (int64), both little-endian, then the 16-byte publisher GID.
"""

from __future__ import annotations

import functools
import math
import struct
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.pipeline.controller import Command
from respilot.transport.keys import JOINT_STATE_TYPE

__all__ = [
    "GID_SIZE",
    "JointStateValues",
    "decode_joint_state",
    "encode_joint_state",
    "parse_rmw_attachment",
    "rmw_attachment",
    "typestore",
]

GID_SIZE = 16
"""Bytes of an rmw publisher GID (RMW_GID_STORAGE_SIZE)."""

_ATTACHMENT = struct.Struct("<qq")


@functools.cache
def typestore() -> Any:
    """rosbags' ROS 2 Jazzy type store (JointState is the same message in Humble, Jazzy and Kilted)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


class JointStateValues(NamedTuple):
    """A decoded JointState: ``stamp_s`` [s], ``frame_id``, ``names``, ``position_rad``, ``velocity``, ``effort``."""

    stamp_s: float
    frame_id: str
    names: tuple[str, ...]
    position_rad: NDArray[np.float64]
    velocity: NDArray[np.float64]
    effort: NDArray[np.float64]


def _stamp(stamp_s: float) -> tuple[int, int]:
    if not math.isfinite(stamp_s):
        raise InvalidInputError(f"a JointState stamp must be finite, got {stamp_s}")
    sec = math.floor(stamp_s)
    nanosec = round((stamp_s - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    if not -(2**31) <= sec < 2**31:
        raise InvalidInputError(f"a JointState stamp must fit builtin_interfaces/Time (int32 seconds), got {stamp_s} s")
    return sec, nanosec


def encode_joint_state(
    command: Command, joint_names: tuple[str, ...] | list[str], *, stamp_offset_s: float = 0.0, frame_id: str = ""
) -> bytes:
    """The CDR bytes of ``command`` as a ``sensor_msgs/msg/JointState`` (names, positions, stamp)."""
    q = np.asarray(command.q, dtype=np.float64)
    if q.shape != (len(joint_names),):
        raise InvalidInputError(f"command has shape {q.shape}, but the hand has {len(joint_names)} joints")
    if not np.isfinite(q).all():
        raise InvalidInputError(f"refusing a non-finite command at t={command.time_s}")
    store = typestore()
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    JointState = store.types[JOINT_STATE_TYPE]
    sec, nanosec = _stamp(float(command.time_s) + float(stamp_offset_s))
    message = JointState(
        header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id),
        name=list(joint_names),
        position=q.copy(),
        velocity=np.zeros(0, dtype=np.float64),
        effort=np.zeros(0, dtype=np.float64),
    )
    return bytes(store.serialize_cdr(message, JOINT_STATE_TYPE))


def decode_joint_state(data: bytes | bytearray | memoryview, *, key_expr: str = "joint_states") -> JointStateValues:
    """Read a CDR ``sensor_msgs/msg/JointState``; raises InvalidInputError on bytes that are not one."""
    try:
        message = typestore().deserialize_cdr(bytes(data), JOINT_STATE_TYPE)
    except Exception as error:  # rosbags raises struct, index, unicode and value errors on bad bytes
        raise InvalidInputError(f"{key_expr}: not a CDR sensor_msgs/msg/JointState ({type(error).__name__}: {error})") from None
    stamp = message.header.stamp
    return JointStateValues(
        stamp.sec + stamp.nanosec * 1e-9,
        message.header.frame_id,
        tuple(message.name),
        np.asarray(message.position, dtype=np.float64),
        np.asarray(message.velocity, dtype=np.float64),
        np.asarray(message.effort, dtype=np.float64),
    )


def rmw_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The attachment rmw_zenoh reads from every sample: int64 sequence number, int64 timestamp [ns], 16-byte GID."""
    if len(gid) != GID_SIZE:
        raise InvalidInputError(f"an rmw GID has {GID_SIZE} bytes, got {len(gid)}")
    return _ATTACHMENT.pack(int(sequence_number), int(source_timestamp_ns)) + bytes(gid)


def parse_rmw_attachment(data: bytes | bytearray | memoryview) -> tuple[int, int, bytes]:
    """``(sequence_number, source_timestamp_ns, gid)`` of an rmw_zenoh attachment."""
    raw = bytes(data)
    if len(raw) != _ATTACHMENT.size + GID_SIZE:
        raise InvalidInputError(f"an rmw_zenoh attachment has {_ATTACHMENT.size + GID_SIZE} bytes, got {len(raw)}")
    sequence_number, timestamp_ns = _ATTACHMENT.unpack_from(raw)
    return sequence_number, timestamp_ns, raw[_ATTACHMENT.size :]
