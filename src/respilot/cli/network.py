"""Command-line options for the Zenoh transport, shared by ``teleop --source zenoh`` and ``replay``."""

from __future__ import annotations

import argparse
from typing import Any


def add_network_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="allegro_right", help="the robot name in the key expressions (default allegro_right)")
    parser.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447"
    )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="ENDPOINT", help="Zenoh endpoint to connect to, e.g. tcp/10.0.0.2:7447"
    )
    parser.add_argument(
        "--no-multicast",
        action="store_true",
        help="no multicast scouting: only the --listen/--connect endpoints (loopback tests)",
    )


def open_network_session(args: argparse.Namespace) -> Any:
    from respilot.transport.session import SessionOptions, open_session

    return open_session(
        SessionOptions(
            listen=tuple(args.listen),
            connect=tuple(args.connect),
            multicast_scouting=not args.no_multicast,
            gossip_scouting=not args.no_multicast,
        )
    )
