"""``respilot glove-sim``: a simulated Manus glove, and the glove options ``teleop`` reads live frames with.

``glove-sim`` publishes :class:`~respilot.live.glove_sim.SimulatedGlove` at the glove's rate as the vendor's
ROS 2 message over Zenoh (``--format ros2``, the rmw_zenoh key of ``--topic``), as JSON lines on stdout or to
one TCP client (``--format jsonl [--tcp-port P]``), or as respilot's own frames (``--format respilot``, on
``respilot/<robot>/hand_frame``). ``--disconnect-after N`` stops abruptly after N samples (a JSON-lines
stream ends with half a line), ``--malformed-every K`` sends a broken message after every K-th sample: both
for testing the receiving side. Run it as ``python -m respilot.cli.glove_sim`` as well.

For ``teleop``: :func:`add_glove_options` adds ``--manus-topic``, ``--manus-domain-id``, ``--manus-type-hash``,
``--manus-settings`` and ``--glove-stream``; :func:`build_live_source` returns the frame source that
``--source`` names (``zenoh``, ``manus-ros2`` or ``manus-jsonl``).
"""

from __future__ import annotations

import argparse
import socket
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from respilot.cli.network import add_network_options, open_network_session
from respilot.errors import ConfigError, RespilotError

__all__ = ["LIVE_SOURCES", "add_glove_options", "build_live_source", "glove_settings", "main", "register", "run"]

LIVE_SOURCES = ("zenoh", "manus-ros2", "manus-jsonl")
"""The ``--source`` values :func:`build_live_source` knows."""


def add_glove_options(parser: argparse.ArgumentParser) -> None:
    """The options of the Manus glove sources (``teleop --source manus-ros2`` / ``manus-jsonl``)."""
    parser.add_argument("--manus-topic", default="manus_glove_0", help="the glove's ROS 2 topic (default manus_glove_0)")
    parser.add_argument("--manus-domain-id", type=int, default=0, help="the ROS 2 domain id (default 0)")
    parser.add_argument(
        "--manus-type-hash", default=None, help="subscribe to this type hash only (default: any, so Humble and Jazzy graphs)"
    )
    parser.add_argument(
        "--manus-settings", type=Path, default=None, metavar="FILE", help="the operator's glove settings (.yaml or .json)"
    )
    parser.add_argument(
        "--glove-stream", default=None, metavar="SOURCE", help="JSON-lines glove stream: a file, - (stdin) or tcp://host:port"
    )
    parser.add_argument(
        "--stall-timeout", type=float, default=0.1, help="a live source with no frame for this long is stalled [s] (default 0.1)"
    )


def glove_settings(args: argparse.Namespace) -> Any:
    """The :class:`~respilot.live.manus.ManusSettings` of ``--manus-settings`` (the side from ``--side`` if it names none)."""
    from respilot.live.manus import ManusSettings

    side = getattr(args, "side", None) or "right"
    if args.manus_settings is None:
        return ManusSettings(side=side)
    return ManusSettings.load(args.manus_settings, side=side)


def build_live_source(args: argparse.Namespace, session: Any) -> Any:
    """The live frame source ``args.source`` names: ``zenoh`` (respilot's frames), ``manus-ros2`` or ``manus-jsonl``.

    ``session`` is an open Zenoh session (unused, and may be None, for ``manus-jsonl``).
    """
    source = args.source
    if source == "zenoh":
        from respilot.transport.sources import ZenohFrameSource

        return ZenohFrameSource(session, args.robot, stall_timeout_s=args.stall_timeout)
    if source == "manus-ros2":
        from respilot.live.manus_ros2 import ManusRos2Source

        return ManusRos2Source(
            session,
            args.manus_topic,
            settings=glove_settings(args),
            domain_id=args.manus_domain_id,
            type_hash=args.manus_type_hash,
            stall_timeout_s=args.stall_timeout,
        )
    if source == "manus-jsonl":
        from respilot.live.jsonl import ManusJsonlSource

        if not args.glove_stream:
            raise ConfigError("--source manus-jsonl needs --glove-stream (a file, - or tcp://host:port)")
        return ManusJsonlSource(args.glove_stream, settings=glove_settings(args), stall_timeout_s=args.stall_timeout)
    raise ConfigError(f"unknown live source {source!r}; known: {', '.join(LIVE_SOURCES)}")


class _Emitter(ABC):
    """Sends samples in one format; ``broken`` sends one malformed message, ``cut`` ends abruptly."""

    where = ""

    @abstractmethod
    def send(self, sample: Any) -> None:
        """Send one glove sample."""

    @abstractmethod
    def broken(self) -> None:
        """Send one malformed message (a test of the receiver)."""

    def cut(self) -> None:
        self.close()

    def close(self) -> None:  # noqa: B027 (nothing to release unless the format holds a connection)
        """Release the connection, if the format holds one."""


class _LineEmitter(_Emitter):
    def __init__(self, args: argparse.Namespace) -> None:
        from respilot.live.jsonl import sample_to_json

        self._to_json = sample_to_json
        self._server: socket.socket | None = None
        self._client: socket.socket | None = None
        if args.tcp_port is None:
            self.where = "stdout"
            self._write: Callable[[bytes], None] = self._write_stdout
            return
        self._server = socket.create_server((args.tcp_host, args.tcp_port))
        self._server.settimeout(args.wait)
        host, port = self._server.getsockname()[:2]
        self.where = f"tcp://{host}:{port}"
        print(f"glove-sim: serving JSON lines on {self.where}", file=sys.stderr, flush=True)
        try:
            self._client, _ = self._server.accept()
        except TimeoutError:
            self.close()
            raise ConfigError(f"nobody connected to {self.where} within {args.wait:g} s") from None
        self._write = self._client.sendall

    @staticmethod
    def _write_stdout(data: bytes) -> None:
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()

    def send(self, sample: Any) -> None:
        self._write((self._to_json(sample) + "\n").encode())

    def broken(self) -> None:
        self._write(b'{"side": "Right", "ergonomics": \n')

    def cut(self) -> None:
        self._write(b'{"side": "Right", "ergo')  # half a line, then the stream ends
        self.close()

    def close(self) -> None:
        for sock in (self._client, self._server):
            if sock is not None:
                sock.close()
        self._client = self._server = None


class _ZenohEmitter(_Emitter):
    def __init__(self, args: argparse.Namespace) -> None:
        from respilot.transport.sinks import wait_for_subscribers

        self._session = open_network_session(args)
        if args.format == "ros2":
            from respilot.live.manus_ros2 import ManusRos2Publisher

            self._publisher: Any = ManusRos2Publisher(
                self._session, args.topic, domain_id=args.domain_id, type_hash=args.type_hash or None, block=True
            )
            self._send: Callable[[Any], Any] = self._publisher.publish
        else:
            from respilot.live.manus import ManusSettings, sample_to_frame
            from respilot.transport.sinks import ZenohFramePublisher

            self._publisher = ZenohFramePublisher(self._session, args.robot, side=args.side, block=True)
            settings = ManusSettings(side=args.side)
            self._send = lambda sample: self._publisher.publish(sample_to_frame(sample, settings, timestamp_s=sample.t_source_s))
        self.where = self._publisher.key_expr
        if not wait_for_subscribers(self._publisher.publisher, args.wait):
            print(f"glove-sim: warning: nobody subscribed to {self.where} within {args.wait:g} s", file=sys.stderr)

    def send(self, sample: Any) -> None:
        self._send(sample)

    def broken(self) -> None:
        import zenoh

        self._session.put(self.where, b"\x00\x01\x00\x00 not a glove message", congestion_control=zenoh.CongestionControl.BLOCK)

    def close(self) -> None:
        if self._session is not None:
            self._publisher.close()
            self._session.close()
            self._session = None


def run(args: argparse.Namespace) -> int:
    from respilot.live.glove_sim import SimulatedGlove

    if not 0 < args.rate <= 2000:
        raise ConfigError(f"--rate must be in (0, 2000] Hz, got {args.rate}")
    if not args.duration > 0:
        raise ConfigError(f"--duration must be positive, got {args.duration}")
    for name in ("disconnect_after", "malformed_every"):
        if getattr(args, name) is not None and getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    if args.tcp_port is not None and args.format != "jsonl":
        raise ConfigError("--tcp-port serves JSON lines: use it with --format jsonl")
    glove = SimulatedGlove(side=args.side, seed=args.seed, skeleton=not args.no_skeleton)
    emitter: _Emitter = _LineEmitter(args) if args.format == "jsonl" else _ZenohEmitter(args)
    n = max(1, round(args.duration * args.rate))
    sent, cut = 0, False
    start = time.monotonic()
    try:
        for k in range(n):
            if args.disconnect_after is not None and k == args.disconnect_after:
                cut = True
                break
            delay = start + k / args.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            emitter.send(glove.sample(k / args.rate, seq=k))
            sent += 1
            if args.malformed_every is not None and sent % args.malformed_every == 0:
                emitter.broken()
    except (BrokenPipeError, ConnectionResetError):
        print(f"glove-sim: the receiver on {emitter.where} went away after {sent} samples", file=sys.stderr)
    finally:
        emitter.cut() if cut else emitter.close()
    how = "then cut the stream" if cut else f"over {time.monotonic() - start:.2f} s"
    print(f"glove-sim: sent {sent} {args.side} glove samples as {args.format} to {emitter.where}, {how}", file=sys.stderr)
    return 0


def _add_sim_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--format", choices=("ros2", "jsonl", "respilot"), default="ros2", help="what to publish (default ros2)")
    parser.add_argument("--rate", type=float, default=120.0, help="samples per second (default 120, the glove's)")
    parser.add_argument("--duration", type=float, default=10.0, help="how long to publish [s] (default 10)")
    parser.add_argument("--side", choices=("right", "left"), default="right", help="which glove (default right)")
    parser.add_argument("--seed", type=int, default=0, help="draws the motion's frequencies and the wrist pose (default 0)")
    parser.add_argument("--topic", default="manus_glove_0", help="--format ros2: the ROS 2 topic (default manus_glove_0)")
    parser.add_argument("--domain-id", type=int, default=0, help="--format ros2: the ROS 2 domain id (default 0)")
    parser.add_argument("--type-hash", default="", help="--format ros2: the type hash in the key (default RIHS01 of the message)")
    parser.add_argument("--tcp-port", type=int, default=None, help="--format jsonl: serve one TCP client on this port")
    parser.add_argument("--tcp-host", default="127.0.0.1", help="--format jsonl: the address to serve on (default 127.0.0.1)")
    parser.add_argument("--wait", type=float, default=10.0, help="seconds to wait for a subscriber or client (default 10)")
    parser.add_argument("--no-skeleton", action="store_true", help="send ergonomics only (no raw skeleton nodes)")
    parser.add_argument("--disconnect-after", type=int, default=None, metavar="N", help="stop abruptly after N samples")
    parser.add_argument("--malformed-every", type=int, default=None, metavar="K", help="send a broken message after every K-th")
    add_network_options(parser)


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    sim = commands.add_parser(
        "glove-sim",
        help="a simulated Manus glove: publish a synthetic operator as the vendor's ROS 2 message, JSON lines or frames",
        description="Publishes a synthetic operator's motion (angles and the 25 raw skeleton nodes) at the glove's rate: "
        "--format ros2 over Zenoh on the rmw_zenoh key of --topic (teleop --source manus-ros2), --format jsonl on "
        "stdout or to one TCP client (teleop --source manus-jsonl --glove-stream tcp://...), --format respilot on "
        "respilot/<robot>/hand_frame (teleop --source zenoh). The Zenoh formats need respilot[net].",
    )
    _add_sim_options(sim)
    sim.set_defaults(run=run)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m respilot.cli.glove_sim``: the command without the ``respilot`` front end."""
    parser = argparse.ArgumentParser(prog="respilot glove-sim", description=__doc__.split("\n\n")[0] if __doc__ else None)
    _add_sim_options(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except RespilotError as error:
        print(f"respilot glove-sim: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
