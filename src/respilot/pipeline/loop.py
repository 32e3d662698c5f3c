"""The control loop: frames from a source to the retargeting worker, commands at a fixed rate to a sink.

Each tick (1/rate seconds of the control clock): poll the toggle source, take the newest frame the
source has and, if it is new, hand it to the worker with the toggle events that arrived since the
previous frame (every toggle is applied with the frame after it); take the worker's newest result if one
is ready; tick the controller (the filter moves toward the latest q_c) and write its command. The tick
never waits for a solve: on the wall clock (``realtime=True``) the worker runs on its own thread
(:class:`~respilot.pipeline.worker.ThreadedWorker`) and a slow frame only makes q_c older; on a
simulated clock (``realtime=False``, replays and tests) it runs inline and the run is deterministic.

Errors never end the loop: an exception from the source, the toggles or the sink is counted and kept
(with its type and the control time) and the loop goes on, unless the sink raises
:class:`~respilot.errors.RunStopped` (it cannot go on: a simulation gone unstable), which ends the run;
the pipeline's own errors come back as held results. How late each tick fired (wall clock) is recorded in
:attr:`RunStats.tick_late`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from respilot.errors import RunStopped
from respilot.frames import HandFrame
from respilot.io.toggles import ToggleEvent, ToggleSource
from respilot.pipeline.controller import Controller
from respilot.pipeline.core import Pipeline, PipelineResult
from respilot.pipeline.latency import LatencyHistogram
from respilot.pipeline.sinks import CommandSink
from respilot.pipeline.worker import InlineWorker, RetargetingWorker, ThreadedWorker

__all__ = ["MAX_KEPT_ERRORS", "FrameSource", "LoopRunner", "RecordedFrames", "RunStats"]

MAX_KEPT_ERRORS = 100
"""Error messages kept per run (all are counted)."""


class FrameSource(Protocol):
    def poll(self, now_s: float) -> HandFrame | None:
        """The newest frame available at control-clock time ``now_s`` (None if none yet)."""
        ...


class RecordedFrames:
    """Replays frames by their timestamps: at control time ``now_s`` the newest frame with
    ``timestamp_s - first_timestamp <= now_s - start_s`` is available."""

    def __init__(self, frames: list[HandFrame], *, start_s: float = 0.0) -> None:
        self.frames = frames
        self.start_s = start_s
        self._times = np.array([f.timestamp_s for f in frames]) - (frames[0].timestamp_s if frames else 0.0)

    def poll(self, now_s: float) -> HandFrame | None:
        index = int(np.searchsorted(self._times, now_s - self.start_s, side="right")) - 1
        return self.frames[index] if index >= 0 else None


@dataclass
class RunStats:
    """What a run did.

    Attributes:
        ticks: control ticks run.
        frames: frames the worker finished (results taken by the controller).
        submitted_frames: new frames handed to the worker.
        dropped_frames: frames replaced by a newer one before the worker got to them.
        tick_late: how late each tick fired [ms] (wall clock; empty on a simulated clock).
        results: the pipeline results (when kept).
        errors: the first :data:`MAX_KEPT_ERRORS` error messages; ``error_count`` counts them all.
        late_ticks: ticks that fired more than one control period late.
        stopped: why the run ended early (a sink raised :class:`~respilot.errors.RunStopped`), or "".
    """

    ticks: int = 0
    frames: int = 0
    submitted_frames: int = 0
    dropped_frames: int = 0
    tick_late: LatencyHistogram = field(default_factory=LatencyHistogram)
    results: list[PipelineResult] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    error_count: int = 0
    late_ticks: int = 0
    stopped: str = ""

    def error(self, where: str, now_s: float, error: Exception) -> None:
        self.error_count += 1
        if len(self.errors) < MAX_KEPT_ERRORS:
            self.errors.append(f"t={now_s:.3f} s: {where}: {type(error).__name__}: {error}")


class LoopRunner:
    """Drives a pipeline from a frame source into a sink through a controller at ``rate_hz``.

    Args:
        controller: the filter and safety at the control rate.
        pipeline: what the worker runs (or a ready :class:`RetargetingWorker`, which the caller closes).
        source: where frames come from.
        sink: where commands go (closed at the end of :meth:`run`).
        toggles: where toggle events come from (pedals, keys, a script): a source, several, or None.
        rate_hz: the control rate (default: the controller's).
        clock, sleep: the wall clock and how to wait on it (injected in tests).
        on_result: called with each pipeline result the controller takes (a live view, a recorder, a
            soak test's statistics), on the control thread; its exceptions are counted like the sink's.
        on_frame: called with each new frame handed to the worker (a recorder), on the control thread; its
            exceptions are counted too.
    """

    def __init__(
        self,
        controller: Controller,
        pipeline: Pipeline | RetargetingWorker,
        source: FrameSource,
        sink: CommandSink,
        *,
        toggles: ToggleSource | Sequence[ToggleSource] | None = None,
        rate_hz: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        on_result: Callable[[PipelineResult], None] | None = None,
        on_frame: Callable[[HandFrame], None] | None = None,
    ) -> None:
        self.controller = controller
        self.pipeline = pipeline
        self.source = source
        self.sink = sink
        sources = () if toggles is None else (tuple(toggles) if isinstance(toggles, (list, tuple)) else (toggles,))
        self.toggles: tuple[ToggleSource, ...] = sources
        self.rate_hz = rate_hz if rate_hz is not None else controller.config.control_rate_hz
        self.clock = clock
        self.sleep = sleep
        self.on_result = on_result
        self.on_frame = on_frame

    def _worker(self, realtime: bool) -> tuple[RetargetingWorker, bool]:
        if isinstance(self.pipeline, RetargetingWorker):
            return self.pipeline, False
        return (ThreadedWorker(self.pipeline) if realtime else InlineWorker(self.pipeline)), True

    def run(
        self,
        *,
        duration_s: float | None = None,
        max_ticks: int | None = None,
        realtime: bool = True,
        keep_results: bool = True,
        responsive: bool = False,
    ) -> RunStats:
        """Run until ``duration_s`` of control time or ``max_ticks`` ticks (at least one must be given).

        ``responsive`` (wall clock only): instead of sleeping to the next tick, the loop also wakes when a
        frame arrives (a source with ``set_wakeup``, e.g. the Zenoh frame source) and when the worker has a
        result (:class:`~respilot.pipeline.worker.ThreadedWorker`, ``ProcessWorker``), hands the frame over at
        once and ticks as soon as the result is there; the next tick follows one period later. A frame then
        reaches the command in about a solve's time instead of up to two control periods later. Ticks are
        no longer evenly spaced, so each one tells the filter how many periods it spans (the filter keeps
        its time constant); a sink that needs even ticks (the simulated hand) wants the fixed grid.
        """
        if duration_s is None and max_ticks is None:
            raise ValueError("give duration_s or max_ticks")
        ticks = max_ticks if max_ticks is not None else round(float(duration_s or 0.0) * self.rate_hz)
        stats = RunStats()
        worker, owned = self._worker(realtime)
        state = _RunState(worker, stats, keep_results)
        try:
            if responsive and realtime:
                self._run_responsive(state, math.inf if max_ticks is None else max_ticks, duration_s)
            else:
                self._run_grid(state, ticks, realtime)
        finally:
            stats.dropped_frames = worker.dropped_frames
            for message in worker.errors:
                stats.error("worker", stats.ticks / self.rate_hz, RuntimeError(message))
            for part in (self.source, worker):
                if hasattr(part, "set_wakeup"):
                    part.set_wakeup(None)
            if owned:
                worker.close()
            self.sink.close()
        return stats

    def _run_grid(self, state: _RunState, ticks: int, realtime: bool) -> None:
        period = 1.0 / self.rate_hz
        stats = state.stats
        start = self.clock() if realtime else 0.0
        for k in range(ticks):
            now = k * period
            if realtime:
                delay = start + now - self.clock()
                if delay > 0:
                    self.sleep(delay)
                late_s = self.clock() - (start + now)
                stats.tick_late.add(late_s * 1e3)
                if late_s > period:
                    stats.late_ticks += 1
            self._take_inputs(state, now, realtime)
            self._take_result(state, now)
            if not self._emit(state, now, 1.0):
                break

    def _run_responsive(self, state: _RunState, ticks: float, duration_s: float | None) -> None:
        period = 1.0 / self.rate_hz
        stats = state.stats
        wake = threading.Event()
        for part in (self.source, state.worker):
            if hasattr(part, "set_wakeup"):
                part.set_wakeup(wake.set)
        end_s = math.inf if duration_s is None else float(duration_s)
        start = self.clock()
        next_tick, last_tick = 0.0, -period
        while stats.ticks < ticks:
            now = self.clock() - start
            if now >= end_s:
                break
            if now < next_tick:
                wake.wait(min(next_tick, end_s) - now)
                now = self.clock() - start
                if now >= end_s:
                    break
            wake.clear()
            self._take_inputs(state, now, True)
            result = self._take_result(state, now)
            if now >= next_tick:
                late_s = now - next_tick
                stats.tick_late.add(late_s * 1e3)
                if late_s > period:
                    stats.late_ticks += 1
            elif not result:
                continue
            if not self._emit(state, now, (now - last_tick) / period):
                break
            next_tick, last_tick = now + period, now

    def _take_inputs(self, state: _RunState, now: float, realtime: bool) -> None:
        """Toggle events, and the newest frame to the worker if it is new."""
        for source in self.toggles:
            try:
                # a live source (keys, pedal) stamps events on the wall clock, a script on control time
                live = realtime and getattr(source, "live", False)
                state.pending.extend(source.poll(self.clock() if live else now))
            except Exception as error:
                state.stats.error("toggles", now, error)
        try:
            frame = self.source.poll(now)
        except Exception as error:
            state.stats.error("source", now, error)
            frame = None
        if frame is not None and frame is not state.last_frame:
            state.last_frame = frame
            state.worker.submit(frame, state.pending, now)
            state.stats.submitted_frames += 1
            state.pending = []
            if self.on_frame is not None:
                try:
                    self.on_frame(frame)
                except Exception as error:
                    state.stats.error("on_frame", now, error)

    def _take_result(self, state: _RunState, now: float) -> bool:
        """The worker's newest result to the controller; whether there was one."""
        output = state.worker.poll()
        if output is None:
            return False
        self.controller.update(output.result, received_s=output.received_s)
        state.stats.frames += 1
        if state.keep_results:
            state.stats.results.append(output.result)
        if self.on_result is not None:
            try:
                self.on_result(output.result)
            except Exception as error:
                state.stats.error("on_result", now, error)
        return True

    def _emit(self, state: _RunState, now: float, periods: float) -> bool:
        """One controller tick to the sink; False when the sink stopped the run."""
        stats = state.stats
        try:
            self.sink.write(self.controller.tick(now, periods=periods))
        except RunStopped as error:  # the sink cannot go on (a simulation gone unstable): end the run
            stats.error("sink", now, error)
            stats.stopped = f"t={now:.3f} s: {error}"
            stats.ticks += 1
            return False
        except Exception as error:
            stats.error("sink", now, error)
        stats.ticks += 1
        return True


@dataclass
class _RunState:
    worker: RetargetingWorker
    stats: RunStats
    keep_results: bool
    pending: list[ToggleEvent] = field(default_factory=list)
    last_frame: HandFrame | None = None
