"""Run recording: every command, pipeline result, operator frame and simulated state of a run, as ROS 2 messages in MCAP.

This sits at the end of the data path, beside the robot sink: the control loop hands it each command (it is a
:class:`~respilot.pipeline.sinks.CommandSink`) and each pipeline result (it is a ``LoopRunner`` ``on_result``
callback). Messages are CDR-encoded with ROS 2 message definitions (``ros2msg`` schemas embedded in the file), so
any MCAP or ROS 2 tool (Foxglove, ``ros2 bag``, rosbags, mcap-ros2-support) reads a recording without respilot.

Topics (all ``log_time`` = the recording's origin, a UNIX time taken at construction, plus control-clock time):

- ``/respilot/command`` (``sensor_msgs/msg/JointState``): the command sent, the filtered target q;
- ``/respilot/q_c``, ``/respilot/q_d`` (JointState): each result's safe desired configuration and the
  retargeter's output before the projection; ``/respilot/q_sim`` (JointState): the simulated hand's joints;
- ``/respilot/hand_frame`` (``respilot_msgs/msg/HandFrame``): the operator frame (its ``stamp`` on the source clock);
- ``/respilot/constraints`` (``respilot_msgs/msg/Constraints``): R_c of each result;
- ``/respilot/timings`` (``respilot_msgs/msg/StageTimings``): each result's per-stage wall times [ms];
- ``/respilot/status`` (``respilot_msgs/msg/Status``): each result's status (``source`` "pipeline") and each
  change of the command's (``source`` "command").

Crash safety: the current chunk is closed, written and fsync'ed at the first write at least ``flush_period_s``
after the previous flush, so a killed process leaves a file (without a summary) that
:func:`respilot.recording.export.read_messages` reads up to the last flush.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from respilot import __version__
from respilot.errors import ConfigError, InvalidInputError
from respilot.frames import HandFrame
from respilot.pipeline.controller import Command
from respilot.pipeline.core import PipelineResult

__all__ = ["CUSTOM_MSGDEFS", "METADATA_NAME", "TOPICS", "McapRecorder"]

CUSTOM_MSGDEFS: dict[str, str] = {
    "respilot_msgs/msg/HandFrame": (
        "builtin_interfaces/Time stamp\nstring side\nfloat64[] glove_angles_rad\nfloat64[] keypoints_palm_m\n"
    ),
    "respilot_msgs/msg/Constraints": "builtin_interfaces/Time stamp\nstring[] fingers\nbool[] active\n",
    "respilot_msgs/msg/StageTimings": (
        "builtin_interfaces/Time stamp\n"
        "float64 toggles_ms\n"
        "float64 base_ms\n"
        "float64 residual_ms\n"
        "float64 constraint_ms\n"
        "float64 total_ms\n"
    ),
    "respilot_msgs/msg/Status": "builtin_interfaces/Time stamp\nstring source\nstring status\nstring message\n",
}
"""The custom message definitions (ROS 2 ``.msg`` text, without their dependencies)."""

JOINT_STATE = "sensor_msgs/msg/JointState"
TOPICS: dict[str, str] = {
    "/respilot/command": JOINT_STATE,
    "/respilot/q_c": JOINT_STATE,
    "/respilot/q_d": JOINT_STATE,
    "/respilot/q_sim": JOINT_STATE,
    "/respilot/hand_frame": "respilot_msgs/msg/HandFrame",
    "/respilot/constraints": "respilot_msgs/msg/Constraints",
    "/respilot/timings": "respilot_msgs/msg/StageTimings",
    "/respilot/status": "respilot_msgs/msg/Status",
}
"""Every topic a recording may hold, with its message type."""

METADATA_NAME = "respilot"
"""The MCAP metadata record holding ``joint_names`` and ``fingers`` (JSON lists), ``side``, ``origin_ns`` (the UNIX
time of control time 0) and ``respilot_version``."""

# Small chunks keep a crash's loss to the last flush; zstd still compresses each one.
_CHUNK_SIZE_BYTES = 256 * 1024


def _typestore() -> Any:
    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in CUSTOM_MSGDEFS.items():
        store.register(get_types_from_msg(text, name))
    return store


class McapRecorder:
    """Records a run into the MCAP file ``path`` (written in place, readable up to the last flush after a crash).

    Args:
        path: the .mcap to write (its directory is created).
        joint_names: the hand's joint order (the ``name`` of every JointState).
        fingers: the constrainable fingers (the ``fingers`` of every Constraints message).
        flush_period_s: the longest time [s] between two flushes (chunk closed, file fsync'ed) while writes go on.
        side: the operator's hand, ``"right"`` or ``"left"`` (frames are canonical: a left hand comes mirrored).
        origin_ns: the UNIX time [ns] of control time 0 (default: now).
    """

    def __init__(
        self,
        path: str | Path,
        joint_names: tuple[str, ...] | list[str],
        fingers: tuple[str, ...] | list[str] = (),
        *,
        flush_period_s: float = 1.0,
        side: str = "right",
        origin_ns: int | None = None,
    ) -> None:
        if not (np.isfinite(flush_period_s) and flush_period_s > 0):
            raise ConfigError(f"flush_period_s must be positive, got {flush_period_s}")
        if side not in ("right", "left"):
            raise ConfigError(f"side must be 'right' or 'left', got {side!r}")
        self.path = Path(path)
        self.joint_names = tuple(joint_names)
        self.fingers = tuple(fingers)
        self.flush_period_s = float(flush_period_s)
        self.side = side
        self.origin_ns = time.time_ns() if origin_ns is None else int(origin_ns)
        self.message_count = 0
        self._store = _typestore()
        self._types = self._store.types
        self._latest_s = 0.0
        self._last_status: tuple[str, str] | None = None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # kept open for the whole run, closed in close()
        self._writer = Writer(self._file, chunk_size=_CHUNK_SIZE_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library=f"respilot {__version__}")
        self._channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for topic, msgtype in TOPICS.items():
            if msgtype not in schemas:
                text, _ = self._store.generate_msgdef(msgtype, ros_version=2)
                schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", text.encode())
            self._channels[topic] = self._writer.register_channel(topic, "cdr", schemas[msgtype])
        self._writer.add_metadata(
            METADATA_NAME,
            {
                "joint_names": json.dumps(self.joint_names),
                "fingers": json.dumps(self.fingers),
                "side": side,
                "origin_ns": str(self.origin_ns),
                "respilot_version": __version__,
            },
        )
        self._closed = False
        self._flush()

    # --- what the loop calls ---------------------------------------------------------------------------------

    def write(self, command: Command) -> None:
        """The CommandSink interface: :meth:`write_command`."""
        self.write_command(command)

    def __call__(self, result: PipelineResult) -> None:
        """The ``LoopRunner`` ``on_result`` interface: :meth:`write_result` at the latest control time."""
        self.write_result(result)

    def write_command(self, command: Command) -> None:
        """One control tick's command (``/respilot/command``; ``/respilot/status`` when its status changes)."""
        q = self._joint_vector(command.q, f"command at t={command.time_s}")
        self._latest_s = float(command.time_s)
        stamp_ns = self._stamp_ns(command.time_s)
        self._put("/respilot/command", stamp_ns, self._joint_state(stamp_ns, q))
        status = (str(command.status), command.message)
        if status != self._last_status:
            self._last_status = status
            self._put("/respilot/status", stamp_ns, self._msg("respilot_msgs/msg/Status", stamp_ns, "command", *status))
        self._maybe_flush()

    def write_result(self, result: PipelineResult, received_s: float | None = None) -> None:
        """One pipeline result: q_d, q_c, R_c, timings and status, at control time ``received_s`` (default: the
        latest command's time; the loop calls ``on_result`` just before the tick's command)."""
        at_s = self._latest_s if received_s is None else float(received_s)
        stamp_ns = self._stamp_ns(at_s)
        what = f"result of frame t={result.frame_timestamp_s}"
        self._put("/respilot/q_d", stamp_ns, self._joint_state(stamp_ns, self._joint_vector(result.q_d, what, finite=False)))
        self._put("/respilot/q_c", stamp_ns, self._joint_state(stamp_ns, self._joint_vector(result.q_c, what)))
        active = np.array([f in result.constrained for f in self.fingers], dtype=bool)
        self._put(
            "/respilot/constraints", stamp_ns, self._msg("respilot_msgs/msg/Constraints", stamp_ns, list(self.fingers), active)
        )
        timings = [float(value) for value in result.timings]
        self._put("/respilot/timings", stamp_ns, self._msg("respilot_msgs/msg/StageTimings", stamp_ns, *timings))
        status = self._msg("respilot_msgs/msg/Status", stamp_ns, "pipeline", str(result.status), result.message)
        self._put("/respilot/status", stamp_ns, status)
        self._maybe_flush()

    def write_frame(self, frame: HandFrame, received_s: float | None = None) -> None:
        """One operator frame, logged at control time ``received_s`` (default: the latest command's time); its
        ``stamp`` is the frame's own timestamp (source clock). A missing part is an empty array."""
        at_s = self._latest_s if received_s is None else float(received_s)
        angles = np.zeros(0) if frame.glove_angles_rad is None else np.asarray(frame.glove_angles_rad, dtype=np.float64)
        points = np.zeros(0) if frame.keypoints_palm_m is None else np.asarray(frame.keypoints_palm_m, dtype=np.float64)
        msg = self._types["respilot_msgs/msg/HandFrame"](
            self._time(round(frame.timestamp_s * 1e9)), self.side, angles.copy(), points.reshape(-1).copy()
        )
        self._put("/respilot/hand_frame", self._stamp_ns(at_s), msg)
        self._maybe_flush()

    def write_status(self, component: str, status: str, message: str = "") -> None:
        """A component's status change (a :class:`~respilot.transport.status.StatusMonitor` listener:
        ``frame_source`` stalled, ...) on ``/respilot/status`` at the latest control time."""
        stamp_ns = self._stamp_ns(self._latest_s)
        self._put("/respilot/status", stamp_ns, self._msg("respilot_msgs/msg/Status", stamp_ns, component, status, message))
        self._maybe_flush()

    def write_sim_state(self, t_s: float, q_sim: NDArray[np.float64]) -> None:
        """The simulated hand's joint positions at control time ``t_s`` (``/respilot/q_sim``)."""
        stamp_ns = self._stamp_ns(t_s)
        self._put("/respilot/q_sim", stamp_ns, self._joint_state(stamp_ns, self._joint_vector(q_sim, f"q_sim at t={t_s}")))
        self._maybe_flush()

    def close(self) -> None:
        """Write the summary (indexes, statistics), fsync and close the file; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- encoding --------------------------------------------------------------------------------------------

    def _stamp_ns(self, t_s: float) -> int:
        if not np.isfinite(t_s):
            raise InvalidInputError(f"recording time {t_s} is not finite")
        return self.origin_ns + round(float(t_s) * 1e9)

    def _time(self, stamp_ns: int) -> Any:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        return self._types["builtin_interfaces/msg/Time"](sec, nanosec)

    def _msg(self, msgtype: str, stamp_ns: int, *fields: object) -> Any:
        return self._types[msgtype](self._time(stamp_ns), *fields)

    def _joint_state(self, stamp_ns: int, q: NDArray[np.float64]) -> Any:
        header = self._types["std_msgs/msg/Header"](self._time(stamp_ns), "")
        return self._types[JOINT_STATE](header, list(self.joint_names), q, np.zeros(0), np.zeros(0))

    def _joint_vector(self, q: object, what: str, *, finite: bool = True) -> NDArray[np.float64]:
        vector = np.array(q, dtype=np.float64)
        if vector.shape != (len(self.joint_names),):
            raise InvalidInputError(f"{what}: shape {vector.shape}, expected ({len(self.joint_names)},)")
        if finite and not np.isfinite(vector).all():
            raise InvalidInputError(f"refusing to record a non-finite {what}")
        return vector

    def _put(self, topic: str, stamp_ns: int, msg: Any) -> None:
        if self._closed:
            raise InvalidInputError(f"{self.path}: the recording is closed")
        data = self._store.serialize_cdr(msg, TOPICS[topic])
        self._writer.add_message(self._channels[topic], log_time=stamp_ns, data=data, publish_time=stamp_ns)
        self.message_count += 1

    def _maybe_flush(self) -> None:
        if time.monotonic() - self._flushed_at >= self.flush_period_s:
            self._flush()

    def _flush(self) -> None:
        self._writer.flush()  # closes the chunk in progress and flushes the stream
        os.fsync(self._file.fileno())
        self._flushed_at = time.monotonic()
