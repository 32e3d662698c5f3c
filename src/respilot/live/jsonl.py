"""A JSON-lines glove stream (a file, stdin or a TCP socket) as a live frame source.

Where this sits: a glove bridge that is not on ROS 2 (the vendor's SDK sample in another language, a
logger, ``respilot glove-sim --format jsonl``) writes one JSON object per line; :class:`ManusJsonlSource`
reads the lines on its own thread, converts each with :func:`respilot.live.manus.sample_to_frame` and keeps
the newest frame (:class:`~respilot.io.live_frames.LiveFrameSource`). One line::

    {"side": "Right", "ergonomics": {"ThumbMCPSpread": 12.5, ...}, "timestamp": 12.345, "seq": 17,
     "raw_nodes": [{"node_id": 0, "parent_node_id": 0, "joint_type": "Invalid", "chain_type": "Hand",
                    "position": [0.3, -0.1, 1.0], "orientation": [0, 0, 0, 1]}, ...]}

``side`` and ``ergonomics`` (an object by type name, or a list of ``[type, value]`` pairs, degrees) are
required; ``raw_nodes`` (positions in metres, orientation x, y, z, w optional), ``timestamp`` (the device's
time [s]) and ``seq`` (the sender's count; default: the line's number) are optional.

Where from (:func:`open_glove_stream`): a path (a file or a named pipe), ``-`` for stdin, or
``tcp://host:port``, to which respilot connects as a client. A line that is not JSON, not such an object,
cut off by the end of the stream or longer than ``max_line_bytes`` is counted ``malformed`` and skipped,
never raised into the loop. The end of the stream (end of file, the server closing the socket, a reset)
makes the status ``disconnected``; a regular file is read as fast as it goes (for timed replay, publish
it with ``respilot glove-sim`` or ``respilot replay``).
"""

from __future__ import annotations

import json
import math
import socket
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from respilot.errors import ConfigError, InvalidInputError
from respilot.io.live_frames import LiveFrameSource, ReceivedFrame
from respilot.live.manus import ManusSample, ManusSettings, sample_to_frame
from respilot.live.manus_skeleton import RawNode

__all__ = ["ManusJsonlSource", "open_glove_stream", "sample_from_json", "sample_to_json"]

MAX_LINE_BYTES = 1 << 20
"""Longest line read (a 25-node sample is about 4 kB)."""


def sample_to_json(sample: ManusSample) -> str:
    """One line (no newline) for ``sample``."""
    line: dict[str, Any] = {"side": sample.side.capitalize(), "ergonomics": dict(sample.ergonomics)}
    if math.isfinite(sample.t_source_s):
        line["timestamp"] = sample.t_source_s
    if sample.seq is not None:
        line["seq"] = sample.seq
    if sample.raw_nodes:
        line["raw_nodes"] = [
            {
                "node_id": n.node_id,
                "parent_node_id": n.parent_node_id,
                "joint_type": n.joint_type,
                "chain_type": n.chain_type,
                "position": list(n.position_m),
                "orientation": list(n.orientation_xyzw),
            }
            for n in sample.raw_nodes
        ]
    return json.dumps(line, separators=(",", ":"))


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidInputError(f"{what} must be a number, got {value!r}")
    return float(value)


def _node(item: object, i: int) -> RawNode:
    if not isinstance(item, dict):
        raise InvalidInputError(f"raw_nodes[{i}] must be an object, got {type(item).__name__}")
    try:
        node_id, parent, joint, chain = item["node_id"], item["parent_node_id"], item["joint_type"], item["chain_type"]
        position = item["position"]
    except KeyError as error:
        raise InvalidInputError(f"raw_nodes[{i}] lacks {error.args[0]!r}") from None
    if not (isinstance(node_id, int) and isinstance(parent, int) and isinstance(joint, str) and isinstance(chain, str)):
        raise InvalidInputError(f"raw_nodes[{i}]: node_id, parent_node_id are integers, joint_type, chain_type strings")
    orientation = item.get("orientation", [0.0, 0.0, 0.0, 1.0])
    if not (isinstance(position, list) and len(position) == 3 and isinstance(orientation, list) and len(orientation) == 4):
        raise InvalidInputError(f"raw_nodes[{i}]: position is [x, y, z] and orientation [x, y, z, w]")
    p = tuple(_number(v, f"raw_nodes[{i}].position") for v in position)
    q = tuple(_number(v, f"raw_nodes[{i}].orientation") for v in orientation)
    return RawNode(node_id, parent, joint, chain, (p[0], p[1], p[2]), (q[0], q[1], q[2], q[3]))


def sample_from_json(line: str | bytes, *, where: str = "glove stream") -> ManusSample:
    """The :class:`ManusSample` of one line; raises InvalidInputError naming what is wrong."""
    try:
        data = json.loads(line)
    except (ValueError, UnicodeDecodeError) as error:
        raise InvalidInputError(f"{where}: not JSON ({error})") from None
    if not isinstance(data, dict):
        raise InvalidInputError(f"{where}: a line must be a JSON object, got {type(data).__name__}")
    if "side" not in data or "ergonomics" not in data:
        raise InvalidInputError(f"{where}: a line needs 'side' and 'ergonomics'")
    ergonomics = data["ergonomics"]
    if isinstance(ergonomics, list):
        ergonomics = [tuple(pair) if isinstance(pair, list) else pair for pair in ergonomics]
    elif not isinstance(ergonomics, dict):
        raise InvalidInputError(f"{where}: ergonomics must be an object or a list of [type, value] pairs")
    pairs = list(ergonomics.items()) if isinstance(ergonomics, dict) else ergonomics
    nodes = data.get("raw_nodes")
    if nodes is not None and not isinstance(nodes, list):
        raise InvalidInputError(f"{where}: raw_nodes must be a list")
    try:
        raw = [_node(item, i) for i, item in enumerate(nodes or [])]
        t_s = _number(data["timestamp"], "timestamp") if data.get("timestamp") is not None else math.nan
    except InvalidInputError as error:
        raise InvalidInputError(f"{where}: {error}") from None
    seq = data.get("seq")
    if seq is not None and (isinstance(seq, bool) or not isinstance(seq, int)):
        raise InvalidInputError(f"{where}: seq must be an integer, got {seq!r}")
    return ManusSample(str(data["side"]), pairs, raw or None, t_s, seq)


def open_glove_stream(spec: str | Path, *, connect_timeout_s: float = 5.0) -> tuple[IO[bytes], socket.socket | None, str]:
    """``(binary stream, socket or None, description)`` for a path, ``-`` (stdin) or ``tcp://host:port``.

    Raises:
        ConfigError: a malformed ``tcp://`` address, a server that does not answer, a file that cannot be opened.
    """
    text = str(spec)
    if text == "-":
        return sys.stdin.buffer, None, "stdin"
    if text.startswith("tcp://"):
        host, _, port = text[len("tcp://") :].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(f"a glove stream address looks like tcp://127.0.0.1:7000, got {text!r}")
        try:
            sock = socket.create_connection((host.strip("[]"), int(port)), timeout=connect_timeout_s)
        except OSError as error:
            raise ConfigError(f"cannot connect to the glove stream {text}: {error.strerror or error}") from None
        sock.settimeout(None)
        return sock.makefile("rb"), sock, text
    try:
        return open(text, "rb"), None, text  # closed by the source
    except OSError as error:
        raise ConfigError(f"cannot open the glove stream {text}: {error.strerror or error}") from None


class ManusJsonlSource(LiveFrameSource):
    """The newest frame of a JSON-lines glove stream, read on a background thread (a live frame source).

    Args:
        stream: a path, ``-`` (stdin), ``tcp://host:port``, or an open binary stream.
        settings: the operator's :class:`~respilot.live.manus.ManusSettings`.
        stall_timeout_s, keep, clock, on_frame: as for :class:`~respilot.io.live_frames.LiveFrameSource`.
        connect_timeout_s: how long to wait for a TCP server [s].
        max_line_bytes: longer lines are malformed (and skipped to their end).
    """

    def __init__(
        self,
        stream: str | Path | IO[bytes],
        *,
        settings: ManusSettings | None = None,
        stall_timeout_s: float = 0.1,
        keep: int = 0,
        clock: Callable[[], float] = time.monotonic,
        on_frame: Callable[[ReceivedFrame], None] | None = None,
        connect_timeout_s: float = 5.0,
        max_line_bytes: int = MAX_LINE_BYTES,
    ) -> None:
        super().__init__(stall_timeout_s=stall_timeout_s, keep=keep, clock=clock, on_frame=on_frame)
        self.settings = settings if settings is not None else ManusSettings()
        self.max_line_bytes = int(max_line_bytes)
        self._owned = isinstance(stream, str | Path) and str(stream) != "-"
        if isinstance(stream, str | Path):
            self._stream, self._socket, self.description = open_glove_stream(stream, connect_timeout_s=connect_timeout_s)
        else:
            self._stream, self._socket, self.description = stream, None, str(getattr(stream, "name", "stream"))
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._read, name=f"glove-stream {self.description}", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        line_number = 0
        try:
            while not self._closing.is_set():
                line = self._stream.readline(self.max_line_bytes + 1)
                if not line:
                    self._disconnect(f"{self.description}: end of stream")
                    return
                line_number += 1
                if not line.endswith(b"\n"):
                    if len(line) > self.max_line_bytes:
                        self._reject(f"{self.description}: line {line_number} is longer than {self.max_line_bytes} bytes")
                        while (rest := self._stream.readline(self.max_line_bytes)) and not rest.endswith(b"\n"):
                            pass
                        continue
                    self._reject(f"{self.description}: line {line_number} was cut off by the end of the stream")
                    continue
                if line.strip():
                    self._handle(line, line_number)
        except (OSError, ValueError) as error:  # a reset connection, a stream closed under the reader
            if not self._closing.is_set():
                self._disconnect(f"{self.description}: {error}")
            else:
                self._disconnect(f"{self.description}: closed")

    def _handle(self, line: bytes, line_number: int) -> None:
        arrived_s = self.clock()
        where = f"{self.description}: line {line_number}"
        try:
            sample = sample_from_json(line, where=where)
            frame = sample_to_frame(sample, self.settings, timestamp_s=arrived_s, where=where)
        except (InvalidInputError, ValueError) as error:
            self._reject(error)
            return
        seq = sample.seq if sample.seq is not None else line_number
        self._offer(ReceivedFrame(frame, seq, math.nan, sample.t_source_s), arrived_s)

    def close(self) -> None:
        """Stop reading (idempotent): shuts the socket down and closes what this source opened.

        A reader blocked on a pipe or stdin cannot be woken; its thread (a daemon) ends with the stream.
        """
        if self._closing.is_set():
            return
        self._closing.set()
        if self._socket is not None:
            try:
                self._socket.shutdown(socket.SHUT_RDWR)  # wakes the reader with an end of stream
            except OSError:
                pass  # already gone
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        if self._owned and not self._thread.is_alive():  # closing under a blocked reader would block here
            for closable in (self._stream, self._socket):
                if closable is not None:
                    try:
                        closable.close()
                    except (OSError, ValueError):
                        pass

    def __enter__(self) -> ManusJsonlSource:
        return self
