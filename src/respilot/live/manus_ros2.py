"""The Manus glove's ROS 2 message (``manus_ros2_msgs/msg/ManusGlove``) over Zenoh, as a live frame source.

Where this sits: the vendor's ROS 2 node publishes one ``ManusGlove`` per glove and sample on topics such
as ``/manus_glove_0`` and ``/manus_glove_1``. On rmw_zenoh those samples are Zenoh puts on
``<domain>/<topic>/manus_ros2_msgs::msg::dds_::ManusGlove_/<type hash>`` (:func:`manus_glove_key`), CDR with
its encapsulation header, plus rmw_zenoh's attachment (sequence number, send time, publisher id).
:class:`ManusRos2Source` subscribes there with no ROS 2 installation, decodes with rosbags
(:func:`decode_manus_glove`), converts with :func:`respilot.live.manus.sample_to_frame` and keeps the newest
frame (:class:`~respilot.io.live_frames.LiveFrameSource`; the attachment's sequence number orders frames, its
publisher id tells a restarted node from a late message). :class:`ManusRos2Publisher` is the other end,
for the simulated glove and tests.

The message definitions (:data:`MSG_DEFINITIONS`) are the vendor's ``manus_ros2_msgs``; rosbags computes
their RIHS01 type hash (:func:`manus_glove_type_hash`) for the key a Jazzy (or newer) graph uses. By default
the source subscribes to any type hash (``*`` in the key's last chunk), so it hears a Humble graph
(``TypeHashNotSupported``) and a Jazzy graph alike; a definition that differs from this one then fails to
decode and is counted ``malformed``.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from respilot.errors import InvalidInputError
from respilot.io.live_frames import LiveFrameSource, ReceivedFrame
from respilot.live.manus import ManusSample, ManusSettings, sample_to_frame
from respilot.live.manus_skeleton import RawNode
from respilot.transport.keys import dds_type_name, ros2_topic_key
from respilot.transport.ros2 import GID_SIZE, parse_rmw_attachment, rmw_attachment
from respilot.transport.ros2_graph import ADMIN_SPACE, Ros2GraphPresence, parse_token

__all__ = [
    "DEFAULT_TOPIC",
    "MANUS_GLOVE_TYPE",
    "MSG_DEFINITIONS",
    "ManusRos2Publisher",
    "ManusRos2Source",
    "decode_manus_glove",
    "encode_manus_glove",
    "manus_glove_key",
    "manus_glove_type_hash",
    "manus_typestore",
]

MANUS_GLOVE_TYPE = "manus_ros2_msgs/msg/ManusGlove"
"""The ROS 2 type of the vendor's glove message."""

DEFAULT_TOPIC = "manus_glove_0"
"""The vendor node's topic for the first glove (the second is ``manus_glove_1``)."""

MSG_DEFINITIONS: dict[str, str] = {
    "manus_ros2_msgs/msg/ManusRawNode": (
        "int32 node_id\nint32 parent_node_id\nstring joint_type\nstring chain_type\ngeometry_msgs/Pose pose\n"
    ),
    "manus_ros2_msgs/msg/ManusErgonomics": "string type\nfloat32 value\n",
    MANUS_GLOVE_TYPE: (
        "int32 glove_id\n"
        "string side\n"
        "int32 raw_node_count\n"
        "ManusRawNode[] raw_nodes\n"
        "int32 ergonomics_count\n"
        "ManusErgonomics[] ergonomics\n"
        "geometry_msgs/Quaternion raw_sensor_orientation\n"
        "int32 raw_sensor_count\n"
        "geometry_msgs/Pose[] raw_sensor\n"
    ),
}
"""The ``.msg`` text of the vendor's messages (``ManusGlove`` references the other two and geometry_msgs)."""


@functools.cache
def manus_typestore() -> Any:
    """rosbags' ROS 2 Jazzy type store with the vendor's messages registered (its own instance)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for name, text in MSG_DEFINITIONS.items():  # dependencies first: the dict is in that order
        store.register(get_types_from_msg(text, name))
    return store


@functools.cache
def manus_glove_type_hash() -> str:
    """The RIHS01 type hash of ``manus_ros2_msgs/msg/ManusGlove`` (what rmw_zenoh on Jazzy puts in the key)."""
    return str(manus_typestore().hash_rihs01(MANUS_GLOVE_TYPE))


def manus_glove_key(topic: str = DEFAULT_TOPIC, *, domain_id: int = 0, type_hash: str | None = None) -> str:
    """The rmw_zenoh key of a glove topic; ``type_hash=None`` puts ``*`` in its place (any hash: Humble, Jazzy)."""
    key = ros2_topic_key(topic, MANUS_GLOVE_TYPE, type_hash or manus_glove_type_hash(), domain_id=domain_id)
    return key if type_hash else key.rsplit("/", 1)[0] + "/*"


def encode_manus_glove(sample: ManusSample, *, glove_id: int = 0) -> bytes:
    """The CDR bytes of ``sample`` as a ``ManusGlove`` (side as the vendor writes it: ``Right``/``Left``)."""
    store = manus_typestore()
    types = store.types
    Point, Quaternion, Pose = (types[f"geometry_msgs/msg/{n}"] for n in ("Point", "Quaternion", "Pose"))
    RawNodeMsg = types["manus_ros2_msgs/msg/ManusRawNode"]
    Ergonomics = types["manus_ros2_msgs/msg/ManusErgonomics"]
    Glove = types[MANUS_GLOVE_TYPE]
    nodes = [
        RawNodeMsg(
            node_id=int(n.node_id),
            parent_node_id=int(n.parent_node_id),
            joint_type=n.joint_type,
            chain_type=n.chain_type,
            pose=Pose(position=Point(*map(float, n.position_m)), orientation=Quaternion(*map(float, n.orientation_xyzw))),
        )
        for n in (sample.raw_nodes or ())
    ]
    ergonomics = [Ergonomics(type=str(name), value=float(value)) for name, value in sample.ergonomics]
    message = Glove(
        glove_id=int(glove_id),
        side=sample.side.capitalize(),
        raw_node_count=len(nodes),
        raw_nodes=nodes,
        ergonomics_count=len(ergonomics),
        ergonomics=ergonomics,
        raw_sensor_orientation=Quaternion(0.0, 0.0, 0.0, 1.0),
        raw_sensor_count=0,
        raw_sensor=[],
    )
    return bytes(store.serialize_cdr(message, MANUS_GLOVE_TYPE))


def decode_manus_glove(data: bytes | bytearray | memoryview, *, key_expr: str = DEFAULT_TOPIC) -> ManusSample:
    """A :class:`ManusSample` from the CDR bytes of a ``ManusGlove`` (the message has no time stamp).

    Raises:
        InvalidInputError: bytes that are not a ``ManusGlove``.
    """
    try:
        message = manus_typestore().deserialize_cdr(bytes(data), MANUS_GLOVE_TYPE)
    except Exception as error:  # rosbags raises struct, index, unicode and value errors on bad bytes
        raise InvalidInputError(f"{key_expr}: not a CDR {MANUS_GLOVE_TYPE} ({type(error).__name__}: {error})") from None
    nodes = [
        RawNode(
            int(n.node_id),
            int(n.parent_node_id),
            str(n.joint_type),
            str(n.chain_type),
            (float(n.pose.position.x), float(n.pose.position.y), float(n.pose.position.z)),
            (float(n.pose.orientation.x), float(n.pose.orientation.y), float(n.pose.orientation.z), float(n.pose.orientation.w)),
        )
        for n in message.raw_nodes
    ]
    ergonomics = [(str(e.type), float(e.value)) for e in message.ergonomics]
    return ManusSample(str(message.side), ergonomics, nodes or None)


class ManusRos2Publisher:
    """Publishes glove samples as the vendor's node does on rmw_zenoh (the simulated glove, tests).

    Each put carries rmw_zenoh's attachment: the sequence number (from 1), ``time.time_ns()`` and a random
    publisher id. ``type_hash`` defaults to the RIHS01 hash (a Jazzy graph). ``block``: wait when the network
    is congested instead of dropping (a test or a simulator that must deliver every sample).
    """

    def __init__(
        self,
        session: Any,
        topic: str = DEFAULT_TOPIC,
        *,
        domain_id: int = 0,
        type_hash: str | None = None,
        glove_id: int = 0,
        block: bool = False,
    ) -> None:
        import zenoh

        self.key_expr = manus_glove_key(topic, domain_id=domain_id, type_hash=type_hash or manus_glove_type_hash())
        self.glove_id = glove_id
        self.sent = 0
        self.gid = os.urandom(GID_SIZE)
        self.publisher: Any = session.declare_publisher(
            self.key_expr,
            congestion_control=zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP,
            express=True,
        )
        # in the ROS 2 graph as the vendor's node is: its liveliness tokens go when the glove goes
        self.graph = Ros2GraphPresence(session, "manus_ros2", domain_id=domain_id)
        self.graph.add_publisher(topic, MANUS_GLOVE_TYPE, type_hash or manus_glove_type_hash())

    def publish(self, sample: ManusSample) -> int:
        """Send ``sample``; returns its sequence number."""
        if self.publisher is None:
            raise InvalidInputError("this glove publisher is closed")
        self.sent += 1
        attachment = rmw_attachment(self.sent, time.time_ns(), self.gid)
        self.publisher.put(encode_manus_glove(sample, glove_id=self.glove_id), attachment=attachment)
        return self.sent

    def close(self) -> None:
        if self.publisher is not None:
            self.publisher.undeclare()
            self.publisher = None
            self.graph.close()


class ManusRos2Source(LiveFrameSource):
    """The newest frame of a Manus glove's ROS 2 topic, received over Zenoh (a live frame source).

    Args:
        session: an open ``zenoh.Session`` (not closed here) that reaches the ROS 2 graph's Zenoh router or peers.
        topic: the glove's topic (``manus_glove_0``, ``/manus_glove_1``, a namespaced name).
        settings: the operator's :class:`~respilot.live.manus.ManusSettings` (side, spread signs, zero offsets).
        domain_id: the ROS 2 domain id.
        type_hash: the exact type hash to subscribe to (None: any).
        stall_timeout_s, keep, clock, on_frame: as for :class:`~respilot.io.live_frames.LiveFrameSource`.

    A message that cannot be decoded or converted (another definition, a missing channel, the other glove)
    is counted in ``malformed`` with the reason in ``last_error``; it never raises into Zenoh's thread.
    ``t_sent_s`` of a received frame is the attachment's send time (epoch seconds; NaN without one).

    The source also watches the ROS 2 graph (rmw_zenoh's liveliness tokens, :mod:`respilot.transport.ros2_graph`):
    when the last publisher of the topic leaves it (the vendor's node stopped, its machine went away) the status
    is ``disconnected``, naming the node; ``publishers`` lists the nodes publishing the topic now.
    """

    def __init__(
        self,
        session: Any,
        topic: str = DEFAULT_TOPIC,
        *,
        settings: ManusSettings | None = None,
        domain_id: int = 0,
        type_hash: str | None = None,
        stall_timeout_s: float = 0.1,
        keep: int = 0,
        clock: Callable[[], float] = time.monotonic,
        on_frame: Callable[[ReceivedFrame], None] | None = None,
    ) -> None:
        super().__init__(stall_timeout_s=stall_timeout_s, keep=keep, clock=clock, on_frame=on_frame)
        self.settings = settings if settings is not None else ManusSettings()
        self.key_expr = manus_glove_key(topic, domain_id=domain_id, type_hash=type_hash)
        self.description = self.key_expr
        self._count = 0
        manus_typestore()  # build the type store here, not on Zenoh's thread at the first sample
        self._topic = "/" + topic.strip("/")
        self.publishers: dict[str, str] = {}  # liveliness key -> node name
        self._gone = ""  # why the topic has no publisher left (its last node's token went), or ""
        self._graph: Any = session.liveliness().declare_subscriber(f"{ADMIN_SPACE}/{domain_id}/**", self._on_token, history=True)
        self._subscriber: Any = session.declare_subscriber(self.key_expr, self._on_sample)

    def _on_token(self, sample: Any) -> None:
        import zenoh

        key = str(sample.key_expr)
        try:
            entity = parse_token(key)
        except (InvalidInputError, ValueError):
            return  # not a ROS 2 entity we can read
        if entity.kind != "MP" or entity.topic != self._topic or entity.type_name != dds_type_name(MANUS_GLOVE_TYPE):
            return
        if sample.kind == zenoh.SampleKind.DELETE:
            node = self.publishers.pop(key, entity.node_name)
            if not self.publishers:
                self._gone = f"the glove's node {node} stopped publishing {self._topic}"
                self._disconnect(self._gone)
        else:
            self.publishers[key] = entity.node_name
            self._gone = ""

    def _on_sample(self, sample: Any) -> None:
        arrived_s = self.clock()
        key = str(sample.key_expr)
        self._count += 1
        seq, t_sent_s, stream = self._count, math.nan, None
        if sample.attachment is not None:
            try:
                seq, stamp_ns, gid = parse_rmw_attachment(sample.attachment.to_bytes())
                t_sent_s, stream = stamp_ns * 1e-9, gid
            except InvalidInputError:
                pass  # not rmw_zenoh's attachment: order by arrival
        try:
            glove = decode_manus_glove(sample.payload.to_bytes(), key_expr=key)
            frame = sample_to_frame(glove, self.settings, timestamp_s=arrived_s, where=key)
        except (InvalidInputError, ValueError) as error:
            self._reject(error)
            return
        self._offer(ReceivedFrame(frame, int(seq), float(t_sent_s), float(np.nan)), arrived_s, stream=stream)
        gone = self._gone
        if gone:  # a sample still in flight when its node left the graph: kept, but the glove is gone
            self._disconnect(gone)

    def close(self) -> None:
        """Stop receiving (idempotent)."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._graph.undeclare()
            self._subscriber = None

    def __enter__(self) -> ManusRos2Source:
        return self
