"""The retargeting worker: frames in from the control loop, pipeline results out, never in the loop's way.

The control loop hands each new frame (with the toggle events that arrived before it) to a worker and
picks up whatever result is ready; it never waits for a solve. Two workers keep that contract:

- :class:`ThreadedWorker` runs the pipeline on its own thread. Only the newest frame waits: a frame
  that arrives while another is waiting replaces it (counted in :attr:`dropped_frames`), and its toggle
  events are carried over to the frame that replaces it, so no pedal press is lost. Used on the wall clock.
- :class:`InlineWorker` runs the pipeline when the frame is submitted, so its result is ready at once:
  the same loop on a simulated clock (replays, tests, evaluation) gives the same results on every machine.

Whatever the pipeline does, a worker delivers a result: an exception that escapes it is turned into a
held result naming the exception's type and the frame's time.
"""

from __future__ import annotations

import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import NamedTuple

from respilot.frames import HandFrame
from respilot.io.toggles import ToggleEvent
from respilot.optim.report import Status
from respilot.pipeline.core import Pipeline, PipelineResult, StageTimings

__all__ = ["SWITCH_INTERVAL_S", "InlineWorker", "RetargetingWorker", "ThreadedWorker", "WorkerOutput", "run_safely"]

SWITCH_INTERVAL_S = 2e-4
"""Python's thread switch interval while a :class:`ThreadedWorker` runs [s] (the interpreter's default
is 5 ms). A solve holds the interpreter lock between numpy calls; when the control thread wakes for its
tick it waits for the lock at most about this long instead of up to 5 ms."""


class WorkerOutput(NamedTuple):
    """A finished frame: the pipeline's result and when the frame was received (control clock) [s]."""

    result: PipelineResult
    received_s: float


def run_safely(pipeline: Pipeline, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> WorkerOutput:
    """The pipeline's result for ``frame``, or a held result if an exception escapes it (the last line of defence:
    the pipeline already catches its stages' errors)."""
    try:
        result = pipeline.compute_desired_q(frame, toggles)
    except Exception as error:
        q = pipeline.last_safe_q
        message = f"pipeline: {type(error).__name__} at frame t={frame.timestamp_s:.3f} s: {error}"
        nothing = StageTimings(0.0, 0.0, 0.0, 0.0, 0.0)
        result = PipelineResult(q, Status.HELD, message, pipeline.toggles.active, (), nothing, frame.timestamp_s, 0.0, q)
    return WorkerOutput(result, received_s)


class RetargetingWorker(ABC):
    """Runs the pipeline on the frames the control loop submits.

    Attributes:
        dropped_frames: frames replaced by a newer one before the pipeline got to them.
        processed_frames: frames the pipeline finished.
        errors: what went wrong with the worker itself (a worker process that died), for the loop's report.
    """

    def __init__(self) -> None:
        self.dropped_frames = 0
        self.processed_frames = 0
        self.errors: list[str] = []

    @abstractmethod
    def submit(self, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> None:
        """Hand over a new frame and the toggle events that came before it (never blocks on a solve)."""

    @abstractmethod
    def poll(self) -> WorkerOutput | None:
        """The newest result finished since the last poll, or None."""

    def set_wakeup(self, callback: Callable[[], None] | None) -> None:  # noqa: B027 (inline: results are ready at once)
        """Call ``callback`` (from any thread) whenever a result becomes ready; None stops it. The responsive
        control loop waits on it instead of sleeping to its next tick."""

    def close(self) -> None:  # noqa: B027 (a no-op unless the worker has something to stop)
        """Stop the worker (a no-op for the inline one)."""

    def _run(self, pipeline: Pipeline, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> WorkerOutput:
        output = run_safely(pipeline, frame, toggles, received_s)
        self.processed_frames += 1
        return output


class InlineWorker(RetargetingWorker):
    """Processes each frame when it is submitted (simulated clocks: deterministic, no threads)."""

    def __init__(self, pipeline: Pipeline) -> None:
        super().__init__()
        self.pipeline = pipeline
        self._ready: WorkerOutput | None = None

    def submit(self, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> None:
        self._ready = self._run(self.pipeline, frame, toggles, received_s)

    def poll(self) -> WorkerOutput | None:
        ready, self._ready = self._ready, None
        return ready


class ThreadedWorker(RetargetingWorker):
    """Processes frames on its own thread; the newest frame wins (see the module docstring).

    Args:
        pipeline: the pipeline (used from the worker thread only while the worker runs).
        switch_interval_s: the interpreter's thread switch interval while running (None: leave it).
    """

    def __init__(self, pipeline: Pipeline, *, switch_interval_s: float | None = SWITCH_INTERVAL_S) -> None:
        super().__init__()
        self.pipeline = pipeline
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._pending: tuple[HandFrame, list[ToggleEvent], float] | None = None
        self._ready: WorkerOutput | None = None
        self._stop = False
        self._working = False
        self._wakeup: Callable[[], None] | None = None
        self._previous_interval = sys.getswitchinterval()
        if switch_interval_s is not None:
            sys.setswitchinterval(switch_interval_s)
        self._switch_set = switch_interval_s is not None
        self._thread = threading.Thread(target=self._loop, name="respilot-retargeting", daemon=True)
        self._thread.start()

    def submit(self, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> None:
        with self._lock:
            carried: list[ToggleEvent] = []
            if self._pending is not None:
                self.dropped_frames += 1
                carried = self._pending[1]
            self._pending = (frame, [*carried, *toggles], received_s)
            self._wake.notify()

    def poll(self) -> WorkerOutput | None:
        with self._lock:
            ready, self._ready = self._ready, None
        return ready

    def set_wakeup(self, callback: Callable[[], None] | None) -> None:
        with self._lock:
            self._wakeup = callback

    @property
    def busy(self) -> bool:
        """Whether a frame is waiting or being processed."""
        with self._lock:
            return self._pending is not None or self._working

    def _loop(self) -> None:
        while True:
            with self._lock:
                while self._pending is None and not self._stop:
                    self._wake.wait()
                if self._stop:
                    return
                assert self._pending is not None
                frame, toggles, received_s = self._pending
                self._pending = None
                self._working = True
            output = self._run(self.pipeline, frame, toggles, received_s)  # the lock is free while the pipeline runs
            with self._lock:
                self._ready = output
                self._working = False
                wakeup = self._wakeup
            if wakeup is not None:
                wakeup()

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the thread (after the frame in progress) and restore the switch interval."""
        with self._lock:
            self._stop = True
            self._wake.notify()
        self._thread.join(timeout_s)
        if self._switch_set:
            sys.setswitchinterval(self._previous_interval)
            self._switch_set = False

    def wait_idle(self, timeout_s: float = 5.0, poll_s: float = 1e-3) -> bool:
        """Block until no frame is waiting or being processed (tests, the end of a replay)."""
        deadline = time.monotonic() + timeout_s
        while self.busy:
            if time.monotonic() > deadline:
                return False
            time.sleep(poll_s)
        return True
