"""How a ROS 2 graph on rmw_zenoh learns that respilot publishes a topic: liveliness tokens.

Where this sits: beside :class:`~respilot.transport.sinks.ZenohCommandSink` when it publishes
``sensor_msgs/JointState`` on a ROS 2 topic. Data alone reaches a ROS 2 subscriber on rmw_zenoh, but the graph
(``ros2 topic list``, ``ros2 node list``, a subscriber matching publishers) is built from Zenoh liveliness
tokens under ``@ros2_lv``. rmw_zenoh (Jazzy and newer) declares one per node and one per publisher:

``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/NN/<enclave>/<namespace>/<node name>``
``@ros2_lv/<domain>/<zid>/<node id>/<entity id>/MP/<enclave>/<namespace>/<node name>/<topic>/<type>/<type hash>/<qos>``

where names have each ``/`` replaced by ``%`` (the root namespace and enclave become ``%``, topic
``/joint_states`` becomes ``%joint_states``), ``<type>`` is the DDS name (``sensor_msgs::msg::dds_::JointState_``)
and ``<qos>`` is ``reliability:durability:history,depth:deadline:lifespan:liveliness`` with empty fields for the
default (``::,10:,:,:,,``: reliable, volatile, keep last 10). The tokens live as long as the Zenoh session or
until :meth:`Ros2GraphPresence.close`. This follows rmw_zenoh's own layout; it has been checked by parsing the
tokens the way rmw_zenoh does, not yet against a running ROS 2 graph.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from respilot.errors import InvalidInputError
from respilot.transport.keys import dds_type_name

__all__ = ["ADMIN_SPACE", "DEFAULT_QOS", "Ros2Entity", "Ros2GraphPresence", "mangle_name", "parse_token"]

ADMIN_SPACE = "@ros2_lv"
DEFAULT_QOS = "::,10:,:,:,,"
"""rmw_zenoh's QoS chunk for reliable, volatile, keep-last-10 (the ROS 2 default profile)."""


def mangle_name(name: str) -> str:
    """rmw_zenoh's name mangling: every ``/`` becomes ``%``."""
    return name.replace("/", "%")


@dataclass(frozen=True)
class Ros2Entity:
    """One graph entity parsed back from a token (what a ROS 2 graph cache reads)."""

    domain_id: int
    zid: str
    node_id: str
    entity_id: str
    kind: str
    enclave: str
    namespace: str
    node_name: str
    topic: str = ""
    type_name: str = ""
    type_hash: str = ""
    qos: str = ""


def parse_token(key_expr: str) -> Ros2Entity:
    """Read a token as rmw_zenoh does: 9 chunks for a node, 13 for a publisher, none empty."""
    parts = str(key_expr).split("/")
    if len(parts) < 9 or parts[0] != ADMIN_SPACE or any(not p for p in parts):
        raise InvalidInputError(f"not an rmw_zenoh liveliness token: {key_expr!r}")
    kind = parts[5]
    if kind not in ("NN", "MP", "MS", "SS", "SC"):
        raise InvalidInputError(f"liveliness token {key_expr!r}: unknown entity kind {kind!r}")
    entity = Ros2Entity(int(parts[1]), parts[2], parts[3], parts[4], kind, *(p.replace("%", "/") for p in parts[6:9]))
    if kind == "NN":
        return entity
    if len(parts) != 13:
        raise InvalidInputError(f"liveliness token {key_expr!r}: a {kind} token has 13 chunks, this has {len(parts)}")
    return replace(
        entity,
        topic=parts[9].replace("%", "/"),
        type_name=parts[10].replace("%", "/"),
        type_hash=parts[11],
        qos=parts[12],
    )


class Ros2GraphPresence:
    """A node and its publishers in a ROS 2 graph on rmw_zenoh, as liveliness tokens on ``session``.

    Args:
        session: the open ``zenoh.Session`` the data is published on (its id goes in the tokens).
        node_name: the node's name (``respilot``).
        namespace: its namespace (``/``).
        domain_id: the ROS 2 domain.
    """

    def __init__(self, session: Any, node_name: str = "respilot", *, namespace: str = "/", domain_id: int = 0) -> None:
        if not node_name or "/" in node_name or not namespace.startswith("/"):
            raise InvalidInputError(f"a ROS 2 node needs a plain name and an absolute namespace, got {namespace!r} {node_name!r}")
        self.session = session
        self.domain_id = int(domain_id)
        self.zid = str(session.info.zid())
        self.node_id = "0"
        self._node = f"{ADMIN_SPACE}/{self.domain_id}/{self.zid}/{self.node_id}"
        self._names = f"{mangle_name('/')}/{mangle_name(namespace)}/{mangle_name(node_name)}"
        self._next_entity = 1
        self.keys: list[str] = []
        self._tokens: list[Any] = []
        self._declare(f"{self._node}/{self.node_id}/NN/{self._names}")

    def _declare(self, key_expr: str) -> None:
        self._tokens.append(self.session.liveliness().declare_token(key_expr))
        self.keys.append(key_expr)

    def add_publisher(self, topic: str, ros_type: str, type_hash: str, qos: str = DEFAULT_QOS) -> str:
        """Declare a publisher of ``ros_type`` on ``topic``; returns its token's key expression."""
        name = "/" + topic.strip("/")
        entity_id = str(self._next_entity)
        self._next_entity += 1
        key = f"{self._node}/{entity_id}/MP/{self._names}/{mangle_name(name)}/{dds_type_name(ros_type)}/{type_hash}/{qos}"
        self._declare(key)
        return key

    def close(self) -> None:
        """Undeclare every token (idempotent)."""
        for token in self._tokens:
            token.undeclare()
        self._tokens = []
