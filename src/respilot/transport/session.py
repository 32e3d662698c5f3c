"""Opening a Zenoh session from a few plain options.

Where this sits: everything in :mod:`respilot.transport` publishes and subscribes through one
``zenoh.Session``, opened here. The options cover what an operator station needs: the mode (``peer``,
``client`` or ``router``), where to listen and whom to connect to (``tcp/192.0.2.7:7447``-style
endpoints) and whether to look for peers by UDP multicast. Tests and benchmarks stay on the loopback
interface: :func:`loopback_options` gives one side that listens and one that connects on
``tcp/127.0.0.1:<port>``, multicast scouting off.
"""

from __future__ import annotations

import json
import socket
from dataclasses import dataclass
from typing import Any

from respilot.errors import ConfigError

__all__ = ["MODES", "SessionOptions", "free_tcp_port", "loopback_options", "open_session", "session_config"]

MODES = ("peer", "client", "router")
_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")


def _check_endpoint(endpoint: str) -> str:
    protocol, _, address = endpoint.partition("/")
    if protocol not in _PROTOCOLS or not address:
        raise ConfigError(f"a Zenoh endpoint looks like 'tcp/127.0.0.1:7447' ({', '.join(_PROTOCOLS)}), got {endpoint!r}")
    return endpoint


@dataclass(frozen=True)
class SessionOptions:
    """Attributes:
    mode: ``peer`` (talk to other peers directly), ``client`` (through a router) or ``router``.
    listen: endpoints to listen on, e.g. ``("tcp/0.0.0.0:7447",)``.
    connect: endpoints to connect to.
    multicast_scouting: find peers and routers by UDP multicast (off: only ``connect`` is used).
    gossip_scouting: learn of further peers from the connected ones (off: only ``connect`` and multicast).
    """

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = True
    gossip_scouting: bool = True

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"Zenoh mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        object.__setattr__(self, "listen", tuple(_check_endpoint(e) for e in self.listen))
        object.__setattr__(self, "connect", tuple(_check_endpoint(e) for e in self.connect))
        if self.mode == "client" and not self.connect and not self.multicast_scouting:
            raise ConfigError("a Zenoh client needs a router to connect to (connect endpoints or multicast scouting)")


def session_config(options: SessionOptions) -> Any:
    """The ``zenoh.Config`` of ``options``."""
    import zenoh

    config: dict[str, Any] = {
        "mode": options.mode,
        "scouting": {
            "multicast": {"enabled": options.multicast_scouting},
            "gossip": {"enabled": options.gossip_scouting},
        },
    }
    if options.listen:
        config["listen"] = {"endpoints": list(options.listen)}
    if options.connect:
        config["connect"] = {"endpoints": list(options.connect)}
    return zenoh.Config.from_json5(json.dumps(config))


def open_session(options: SessionOptions | None = None) -> Any:
    """A new ``zenoh.Session`` (close it with ``session.close()``)."""
    import zenoh

    return zenoh.open(session_config(options if options is not None else SessionOptions()))


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def loopback_options(port: int, *, listen: bool) -> SessionOptions:
    """A peer that listens on ``tcp/127.0.0.1:<port>`` (``listen=True``) or connects there (and listens on a
    free loopback port only), with multicast and gossip scouting off: it reaches nothing but this machine."""
    endpoint = (f"tcp/127.0.0.1:{int(port)}",)
    if listen:
        return SessionOptions(mode="peer", listen=endpoint, multicast_scouting=False, gossip_scouting=False)
    return SessionOptions(
        mode="peer", listen=("tcp/127.0.0.1:0",), connect=endpoint, multicast_scouting=False, gossip_scouting=False
    )
