"""A retargeting worker in a process of its own: the control loop and the solver never share an interpreter.

A slow solve is CPU-bound Python and C (the paper's HKVM takes its whole 100 ms budget every frame). On a
worker *thread* it shares the interpreter lock with the control thread, which then wakes up to a few
milliseconds late for its tick. :class:`ProcessWorker` runs the pipeline in a child process (spawned, so it
starts clean), built there by a picklable ``build`` callable (e.g. :func:`respilot.factory.pipeline_recipe`).
The control side keeps at most one frame in flight: a frame that arrives while the child is busy waits in
the parent, a newer one replaces it (counted in :attr:`dropped_frames`, its toggle events carried over), and
it is sent when the child's result comes back, so the pipe never fills and ``submit`` never blocks.

A child that dies is reported in :attr:`errors` (once) and delivers nothing more: the controller then holds
the last command and reports the input stale.
"""

from __future__ import annotations

import multiprocessing
import threading
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

from respilot.errors import RespilotError
from respilot.frames import HandFrame
from respilot.io.toggles import ToggleEvent
from respilot.pipeline.core import Pipeline
from respilot.pipeline.worker import RetargetingWorker, WorkerOutput, run_safely

__all__ = ["ProcessWorker", "WorkerStartError"]

_STOP = ("stop",)


class WorkerStartError(RespilotError, RuntimeError):
    """The worker process could not build its pipeline (the message carries the child's error)."""


def _serve(build: Callable[[], Pipeline], connection: Connection) -> None:
    """The child: build the pipeline, then answer frames with results until told to stop."""
    try:
        pipeline = build()
    except Exception as error:
        connection.send(("failed", f"{type(error).__name__}: {error}"))
        return
    connection.send(("ready", None))
    while True:
        message = connection.recv()
        if message[0] == "stop":
            return
        _, frame, toggles, received_s = message
        connection.send(("result", run_safely(pipeline, frame, toggles, received_s)))


class ProcessWorker(RetargetingWorker):
    """The pipeline built by ``build`` in a spawned child process.

    Args:
        build: a picklable callable that returns the pipeline (called once, in the child).
        start_timeout_s: how long to wait for the child to build it (importing and building takes seconds).

    Raises:
        WorkerStartError: the child could not build the pipeline, or did not answer in time.
    """

    def __init__(self, build: Callable[[], Pipeline], *, start_timeout_s: float = 120.0) -> None:
        super().__init__()
        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe(duplex=True)
        self._process = context.Process(target=_serve, args=(build, child), name="respilot-retargeting", daemon=True)
        self._process.start()
        child.close()
        self._busy = False
        self._waiting: tuple[HandFrame, list[ToggleEvent], float] | None = None
        self._dead = False
        self._closed = False
        self._wakeup: Callable[[], None] | None = None
        self._watcher: threading.Thread | None = None
        self._polled = threading.Event()
        if not self._connection.poll(start_timeout_s):
            self._process.kill()
            raise WorkerStartError(f"the retargeting worker process did not build its pipeline within {start_timeout_s:g} s")
        kind, detail = self._receive_or_fail()
        if kind != "ready":
            self._process.join(5.0)
            raise WorkerStartError(f"the retargeting worker process could not build its pipeline: {detail}")

    def set_wakeup(self, callback: Callable[[], None] | None) -> None:
        """Call ``callback`` when a result is waiting to be polled (a watcher thread waits on the pipe)."""
        self._wakeup = callback
        if callback is not None and (self._watcher is None or not self._watcher.is_alive()):
            self._watcher = threading.Thread(target=self._watch, name="respilot-worker-watch", daemon=True)
            self._watcher.start()

    def _watch(self) -> None:
        while not self._closed and not self._dead and self._wakeup is not None:
            try:
                readable = self._connection.poll(0.05)
            except (EOFError, OSError, ValueError):
                return
            wakeup = self._wakeup
            if readable and wakeup is not None:
                wakeup()
                self._polled.wait(0.05)  # until the loop has taken it, so one result wakes it once
                self._polled.clear()

    def _receive_or_fail(self) -> tuple[str, Any]:
        try:
            message: tuple[str, Any] = self._connection.recv()
        except (EOFError, OSError) as error:
            raise WorkerStartError(f"the retargeting worker process exited while starting ({error!r})") from None
        return message

    def submit(self, frame: HandFrame, toggles: Sequence[ToggleEvent], received_s: float) -> None:
        if self._dead or self._closed:
            return
        if self._busy:
            carried: list[ToggleEvent] = []
            if self._waiting is not None:
                self.dropped_frames += 1
                carried = self._waiting[1]
            self._waiting = (frame, [*carried, *toggles], received_s)
            return
        self._send(frame, list(toggles), received_s)

    def _send(self, frame: HandFrame, toggles: list[ToggleEvent], received_s: float) -> None:
        try:
            self._connection.send(("frame", frame, toggles, received_s))
            self._busy = True
        except (BrokenPipeError, OSError) as error:
            self._died(f"cannot send to the retargeting worker process: {error!r}")

    def poll(self) -> WorkerOutput | None:
        if self._dead or self._closed:
            return None
        newest: WorkerOutput | None = None
        try:
            while self._connection.poll():
                kind, output = self._connection.recv()
                if kind == "result":
                    newest = output
                    self.processed_frames += 1
                    self._busy = False
        except (EOFError, OSError) as error:
            self._died(f"the retargeting worker process stopped answering ({error!r})")
            return newest
        if newest is not None:
            self._polled.set()
        if not self._busy and self._waiting is not None:
            frame, toggles, received_s = self._waiting
            self._waiting = None
            self._send(frame, toggles, received_s)
        if self._busy and not self._process.is_alive():
            self._died(f"the retargeting worker process exited (exit code {self._process.exitcode})")
        return newest

    def _died(self, message: str) -> None:
        if not self._dead:
            self._dead = True
            self.errors.append(message)

    @property
    def pid(self) -> int | None:
        """The worker process's id (for monitoring it)."""
        return self._process.pid

    @property
    def alive(self) -> bool:
        """Whether the child process is running and answering."""
        return not self._dead and not self._closed and self._process.is_alive()

    def close(self, timeout_s: float = 5.0) -> None:
        """Ask the child to stop (after the frame in progress) and wait for it; kill it if it does not."""
        if self._closed:
            return
        self._closed = True
        try:
            self._connection.send(_STOP)
        except (BrokenPipeError, OSError):
            pass
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(timeout_s)
        self._connection.close()
