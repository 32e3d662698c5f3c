"""The Zenoh key expressions respilot publishes and subscribes on, and the ROS 2 key of a topic under rmw_zenoh.

Where this sits: every publisher and subscriber in :mod:`respilot.transport` takes its key from here, so a
glove, the retargeting host and the robot agree on the names. respilot's own keys, one robot per prefix:

====================================  ==================================================  ======================
key expression                        payload                                             who publishes
====================================  ==================================================  ======================
``respilot/<robot>/hand_frame``       :class:`~respilot.transport.messages.HandFrameMessage`  a glove or tracker
``respilot/<robot>/toggle``           :class:`~respilot.transport.messages.ToggleMessage`     pedals, keys
``respilot/<robot>/command``          :class:`~respilot.transport.messages.CommandMessage`    the retargeting host
``respilot/<robot>/status``           :class:`~respilot.transport.messages.StatusMessage`     any component
====================================  ==================================================  ======================

A ROS 2 node on rmw_zenoh (Jazzy and newer) exchanges a topic's messages on the key
``<domain_id>/<fully qualified topic name without its leading and trailing slash>/<DDS type name>/<type hash>``,
for example ``0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e...260e``; the payload is the
message in CDR (with its 4-byte encapsulation header) and every sample carries an attachment (see
:func:`respilot.transport.ros2.rmw_attachment`). The type hash is the message definition's RIHS01 hash,
which rosbags computes (``typestore.hash_rihs01``) and the tests check against :data:`JOINT_STATE_TYPE_HASH`.
ROS 2 Humble has no type hashes: rmw_zenoh there uses ``TypeHashNotSupported`` in their place, so pass
``type_hash=TYPE_HASH_NOT_SUPPORTED`` to talk to a Humble system.
"""

from __future__ import annotations

from respilot.errors import InvalidInputError

__all__ = [
    "JOINT_STATE_TYPE",
    "JOINT_STATE_TYPE_HASH",
    "PREFIX",
    "TYPE_HASH_NOT_SUPPORTED",
    "command_key",
    "dds_type_name",
    "hand_frame_key",
    "joint_state_key",
    "ros2_topic_key",
    "status_key",
    "toggle_key",
]

PREFIX = "respilot"
"""The first chunk of every respilot key."""

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
"""The ROS 2 type of the joint command a robot driver reads."""

JOINT_STATE_TYPE_HASH = "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e"
"""RIHS01 hash of ``sensor_msgs/msg/JointState`` (Jazzy, Kilted: the definition has not changed)."""

TYPE_HASH_NOT_SUPPORTED = "TypeHashNotSupported"
"""What rmw_zenoh on ROS 2 Humble puts in place of the type hash."""

_FORBIDDEN = set("*$#?")


def _check_chunks(value: str, what: str, *, allow_slash: bool) -> str:
    if not isinstance(value, str) or not value:
        raise InvalidInputError(f"{what} must be a non-empty string, got {value!r}")
    bad = sorted(_FORBIDDEN.intersection(value))
    if bad:
        raise InvalidInputError(f"{what} {value!r} contains {''.join(bad)!r}, which a Zenoh key expression reserves")
    if not allow_slash and "/" in value:
        raise InvalidInputError(f"{what} {value!r} must be one key chunk (no '/')")
    if value.startswith("/") or value.endswith("/") or "//" in value or any(c.isspace() for c in value):
        raise InvalidInputError(f"{what} {value!r} has an empty chunk or white space")
    return value


def _robot_key(robot: str, leaf: str) -> str:
    return f"{PREFIX}/{_check_chunks(robot, 'robot name', allow_slash=False)}/{leaf}"


def hand_frame_key(robot: str) -> str:
    """``respilot/<robot>/hand_frame``: operator frames (glove angles and/or keypoints)."""
    return _robot_key(robot, "hand_frame")


def toggle_key(robot: str) -> str:
    """``respilot/<robot>/toggle``: fingertip-constraint toggle presses."""
    return _robot_key(robot, "toggle")


def command_key(robot: str) -> str:
    """``respilot/<robot>/command``: joint commands from the control loop."""
    return _robot_key(robot, "command")


def status_key(robot: str) -> str:
    """``respilot/<robot>/status``: component health (source live or stalled, sink errors, ...)."""
    return _robot_key(robot, "status")


def dds_type_name(ros_type: str) -> str:
    """The DDS-mangled name rmw_zenoh puts in a key: ``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``."""
    parts = ros_type.split("/")
    if len(parts) != 3 or not all(parts) or parts[1] not in ("msg", "srv", "action"):
        raise InvalidInputError(f"a ROS 2 type name looks like 'package/msg/Type', got {ros_type!r}")
    package, kind, name = parts
    return f"{package}::{kind}::dds_::{name}_"


def ros2_topic_key(topic: str, ros_type: str, type_hash: str, *, domain_id: int = 0) -> str:
    """The key rmw_zenoh uses for ``topic`` (``/ns/name`` or ``ns/name``) of ``ros_type`` in ``domain_id``."""
    if not isinstance(domain_id, int) or isinstance(domain_id, bool) or not 0 <= domain_id <= 232:
        raise InvalidInputError(f"a ROS 2 domain id is an integer in 0..232, got {domain_id!r}")
    name = topic.strip("/") if isinstance(topic, str) else topic
    _check_chunks(name, "ROS 2 topic name", allow_slash=True)
    _check_chunks(type_hash, "type hash", allow_slash=False)
    return f"{domain_id}/{name}/{dds_type_name(ros_type)}/{type_hash}"


def joint_state_key(topic: str = "joint_states", *, domain_id: int = 0, type_hash: str = JOINT_STATE_TYPE_HASH) -> str:
    """The rmw_zenoh key of a ``sensor_msgs/msg/JointState`` topic (``/joint_states`` in domain 0 by default)."""
    return ros2_topic_key(topic, JOINT_STATE_TYPE, type_hash, domain_id=domain_id)
