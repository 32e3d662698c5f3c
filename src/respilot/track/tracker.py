"""The camera tracker: the landmarker process in, hand frames and per-frame status out (Zenoh, a recording).

Where this sits: the camera's end of the data path, the counterpart of a glove. :class:`LandmarkerProcess`
runs :mod:`respilot.track.landmarker` in the tracker's own Python (``make track-env`` makes it: MediaPipe
needs numpy<2, respilot numpy>=2) and reads its JSON lines on a thread. :class:`Tracker` converts each
line (:class:`~respilot.track.landmarks.LandmarkConverter`) and hands the frames to a
:class:`~respilot.transport.sinks.ZenohFramePublisher` on ``respilot/<robot>/hand_frame``, and a
:class:`~respilot.transport.messages.StatusMessage` (component ``tracker``) for each frame without one
(``no_hand``, ``wrong_side``, ``bends_backwards``, ``invalid``), when a hand is found again (``tracking``),
at the end (``ended``) and on an error (``error``). What it tracked can be saved as a recording that
``respilot teleop --recording`` and ``respilot replay`` read (:meth:`Tracker.save_recording`).

Times: a frame's ``timestamp_s`` is its time in the video, or for a camera the landmarker's capture time
(``time.monotonic()``) counted from the first frame.
"""

from __future__ import annotations

import os
import queue
import subprocess
import threading
from collections import Counter, deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from respilot.errors import ConfigError, InvalidInputError, RespilotError
from respilot.io.atomic import write_atomic
from respilot.track.landmarks import Conversion, LandmarkConverter, landmarks_from_record, parse_record

__all__ = [
    "COMPONENT",
    "LandmarkerOptions",
    "LandmarkerProcess",
    "TrackSummary",
    "Tracker",
    "TrackerError",
    "default_track_python",
    "find_track_python",
]

COMPONENT = "tracker"
"""The ``component`` of the tracker's status messages."""

TRACK_PYTHON_ENV = "RESPILOT_TRACK_PYTHON"
LANDMARKER = Path(__file__).with_name("landmarker.py")
_REPO = Path(__file__).resolve().parents[3]
_EOF = object()


class TrackerError(RespilotError, RuntimeError):
    """The landmarker could not run or stopped: no environment, a camera or file it cannot open, a crash."""


def default_track_python() -> Path:
    """``$RESPILOT_TRACK_PYTHON``, else ``.venv-track/bin/python`` in the repository (or the current directory)."""
    configured = os.environ.get(TRACK_PYTHON_ENV)
    if configured:
        return Path(configured)
    for root in (_REPO, Path.cwd()):
        candidate = root / ".venv-track" / "bin" / "python"
        if candidate.exists():
            return candidate
    return _REPO / ".venv-track" / "bin" / "python"


def find_track_python(python: str | Path | None = None) -> Path:
    """The tracker environment's Python (``python`` or :func:`default_track_python`); ConfigError if it is missing."""
    path = Path(python) if python is not None else default_track_python()
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ConfigError(
            f"the camera tracker's Python {path} does not exist: run `make track-env` in the respilot checkout "
            f"(it makes .venv-track with MediaPipe 0.10.21), or name another with --python or ${TRACK_PYTHON_ENV}"
        )
    return path


@dataclass(frozen=True)
class LandmarkerOptions:
    """What the landmarker reads and how (see :mod:`respilot.track.landmarker`)."""

    camera: int | None = None
    video: Path | None = None
    max_frames: int | None = None
    model_complexity: int = 1
    min_detection_confidence: float = 0.5
    min_tracking_confidence: float = 0.5
    realtime: bool = False

    def __post_init__(self) -> None:
        if (self.camera is None) == (self.video is None):
            raise InvalidInputError("give exactly one of a camera index or a video file")
        if self.video is not None and not Path(self.video).is_file():
            raise InvalidInputError(f"video file {self.video} does not exist")
        if self.camera is not None and self.camera < 0:
            raise InvalidInputError(f"a camera index is 0 or more, got {self.camera}")
        if self.max_frames is not None and self.max_frames < 1:
            raise InvalidInputError(f"max_frames must be at least 1, got {self.max_frames}")
        if self.model_complexity not in (0, 1):
            raise InvalidInputError(f"model_complexity is 0 (lite) or 1 (full), got {self.model_complexity}")
        for name in ("min_detection_confidence", "min_tracking_confidence"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise InvalidInputError(f"{name} must be in [0, 1], got {getattr(self, name)}")

    def arguments(self) -> list[str]:
        source = ["--video", str(self.video)] if self.video is not None else ["--camera", str(self.camera)]
        rest = [
            "--model-complexity",
            str(self.model_complexity),
            "--min-detection-confidence",
            repr(self.min_detection_confidence),
            "--min-tracking-confidence",
            repr(self.min_tracking_confidence),
        ]
        if self.max_frames is not None:
            rest += ["--max-frames", str(self.max_frames)]
        return source + rest + (["--realtime"] if self.realtime else [])


class LandmarkerProcess:
    """The landmarker as a child process; :meth:`records` yields its lines, parsed, as they come.

    Its stdout is read on one thread, its stderr (MediaPipe's log) on another, of which the last lines are
    kept for error messages. Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, options: LandmarkerOptions, *, python: str | Path | None = None) -> None:
        self.python = find_track_python(python)
        self.options = options
        # -I: the landmarker's folder is not put on sys.path, and respilot is not imported there.
        self.process = subprocess.Popen(
            [str(self.python), "-I", str(LANDMARKER), *options.arguments()],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        self._lines: queue.Queue[object] = queue.Queue()
        self.stderr_tail: deque[str] = deque(maxlen=20)
        self._threads = [
            threading.Thread(target=self._read_stdout, name="landmarker-stdout", daemon=True),
            threading.Thread(target=self._read_stderr, name="landmarker-stderr", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    def _read_stdout(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.strip():
                self._lines.put(line)
        self._lines.put(_EOF)

    def _read_stderr(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.stderr_tail.append(line.rstrip())

    def records(self, *, timeout_s: float = 60.0) -> Iterator[dict[str, Any]]:
        """The landmarker's records in order, until it closes its output; TrackerError if it is silent for ``timeout_s``."""
        while True:
            try:
                line = self._lines.get(timeout=timeout_s)
            except queue.Empty:
                raise TrackerError(f"the landmarker wrote nothing for {timeout_s:g} s{self._log()}") from None
            if line is _EOF:
                return
            assert isinstance(line, str)
            yield parse_record(line)

    def wait(self, timeout_s: float = 10.0) -> int:
        """The exit status, once the process has ended."""
        code = self.process.wait(timeout=timeout_s)
        for thread in self._threads:
            thread.join(timeout=1.0)
        return code

    def _log(self) -> str:
        return "; its last log lines:\n  " + "\n  ".join(self.stderr_tail) if self.stderr_tail else ""

    def close(self) -> None:
        """Stop the process if it still runs (terminate, then kill); idempotent."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        for stream in (self.process.stdout, self.process.stderr):
            if stream is not None:
                stream.close()

    def __enter__(self) -> LandmarkerProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class TrackSummary:
    """What a run did: frames read, per-status counts, frames published, the end, the landmarker's time per frame."""

    source: str = ""
    frames: int = 0
    statuses: Counter[str] = field(default_factory=Counter)
    published: int = 0
    ended: str = ""
    process_ms: list[float] = field(default_factory=list)

    @property
    def median_process_ms(self) -> float:
        return float(np.median(self.process_ms)) if self.process_ms else float("nan")


class Tracker:
    """Runs the landmarker and turns its lines into hand frames and status.

    Args:
        options: the landmarker's source and settings.
        converter: the landmark conversion (mirroring, side).
        frame_publisher: a :class:`~respilot.transport.sinks.ZenohFramePublisher`, or None (no publishing).
        status_publisher: a :class:`~respilot.transport.sinks.ZenohStatusPublisher`, or None.
        python: the tracker environment's Python (default: :func:`default_track_python`).
        record: keep the frames for :meth:`save_recording`.
        on_conversion: called with each frame's :class:`Conversion` (a live view, a test).
    """

    def __init__(
        self,
        options: LandmarkerOptions,
        converter: LandmarkConverter,
        *,
        frame_publisher: Any = None,
        status_publisher: Any = None,
        python: str | Path | None = None,
        record: bool = False,
        on_conversion: Callable[[Conversion], None] | None = None,
    ) -> None:
        self.options = options
        self.converter = converter
        self.frame_publisher = frame_publisher
        self.status_publisher = status_publisher
        self.python = find_track_python(python)
        self.record = record
        self.on_conversion = on_conversion
        self.summary = TrackSummary()
        self.recorded: list[tuple[float, np.ndarray, str, int]] = []
        self._t0_capture_s: float | None = None
        self._tracking = False

    def _status(self, status: str, message: str) -> None:
        if self.status_publisher is not None:
            self.status_publisher.publish(COMPONENT, status, message)

    def _timestamp(self, record: dict[str, Any]) -> float:
        if record.get("t_video_s") is not None:
            return float(record["t_video_s"])
        if self._t0_capture_s is None:
            self._t0_capture_s = float(record["t_capture_s"])
        return float(record["t_capture_s"]) - self._t0_capture_s

    def _frame(self, record: dict[str, Any]) -> None:
        landmarks = landmarks_from_record(record)
        conversion = self.converter.convert(landmarks, self._timestamp(record))
        self.summary.frames += 1
        self.summary.statuses[conversion.status] += 1
        if "process_ms" in record:
            self.summary.process_ms.append(float(record["process_ms"]))
        if conversion.frame is not None:
            if not self._tracking:
                self._status("tracking", f"frame {landmarks.frame}: tracking the {conversion.side} hand")
                self._tracking = True
            if self.frame_publisher is not None:
                self.frame_publisher.side = conversion.side
                self.frame_publisher.publish(conversion.frame)
                self.summary.published += 1
            if self.record:
                points = conversion.frame.keypoints_palm_m
                assert points is not None and conversion.side is not None
                self.recorded.append((conversion.frame.timestamp_s, points, conversion.side, landmarks.frame))
        else:
            self._tracking = False
            self._status(conversion.status, conversion.message)
        if self.on_conversion is not None:
            self.on_conversion(conversion)

    def run(self, *, timeout_s: float = 60.0) -> TrackSummary:
        """Track until the video ends, ``max_frames`` is reached or the landmarker stops; TrackerError on its errors."""
        with LandmarkerProcess(self.options, python=self.python) as process:
            try:
                for record in process.records(timeout_s=timeout_s):
                    kind = record["kind"]
                    if kind == "ready":
                        self.summary.source = str(record.get("source", ""))
                    elif kind == "frame":
                        self._frame(record)
                    elif kind == "ended":
                        self.summary.ended = str(record.get("reason", "ended"))
                        self._status("ended", f"{self.summary.source}: {self.summary.ended} after {record.get('frames')} frames")
                    else:
                        message = str(record.get("message", "unknown error"))
                        self._status("error", message)
                        raise TrackerError(f"the landmarker failed: {message}")
                code = process.wait()
            except KeyboardInterrupt:
                self.summary.ended = "interrupted"
                self._status("ended", f"{self.summary.source}: interrupted after {self.summary.frames} frames")
                return self.summary
            if code != 0 or not self.summary.ended:
                message = f"the landmarker stopped (exit status {code}) after {self.summary.frames} frames{process._log()}"
                self._status("error", message.splitlines()[0])
                raise TrackerError(message)
        return self.summary

    def save_recording(self, path: str | Path) -> int:
        """Write the tracked frames as a recording (``t``, canonical ``keypoints``, per-frame ``side`` and
        landmarker ``frame``); returns how many. InvalidInputError if no frame had a hand."""
        if not self.recorded:
            raise InvalidInputError(f"no frame had a usable hand, so there is nothing to record in {path}")
        t_s = np.array([r[0] for r in self.recorded], dtype=np.float64)
        keypoints = np.stack([r[1] for r in self.recorded])
        sides = np.array([r[2] for r in self.recorded])
        frames = np.array([r[3] for r in self.recorded], dtype=np.int64)

        def write(file: Any) -> None:
            np.savez(file, t=t_s, keypoints=keypoints, side=sides, frame=frames)

        write_atomic(path, write)
        return len(self.recorded)
