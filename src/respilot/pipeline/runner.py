"""The loop: read frames from a source, tick the controller at a fixed rate, write commands to a sink.

Each tick (1/rate seconds of the control clock): poll the toggle source, take the newest frame the
source has (if it is new, run the pipeline on it with the toggles that arrived since the previous
frame; toggles without a frame wait for the next one, so every toggle is attached to the frame it
applied to), tick the controller and write its command. With ``realtime=False`` the clock is simulated
(no sleeping): replays and tests run as fast as the machine allows, with the same tick sequence.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from respilot.errors import RespilotError
from respilot.frames import HandFrame
from respilot.io.toggles import ToggleEvent, ToggleSource
from respilot.pipeline.controller import Controller
from respilot.pipeline.core import PipelineResult
from respilot.pipeline.sinks import CommandSink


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
    """What a run did: ticks, frames processed, per-frame results, late ticks (realtime only)."""

    ticks: int = 0
    frames: int = 0
    late_ticks: int = 0
    results: list[PipelineResult] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)


class LoopRunner:
    """Drives a controller from a frame source into a sink at ``rate_hz``."""

    def __init__(
        self,
        controller: Controller,
        source: FrameSource,
        sink: CommandSink,
        *,
        toggles: ToggleSource | None = None,
        rate_hz: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.controller = controller
        self.source = source
        self.sink = sink
        self.toggles = toggles
        self.rate_hz = rate_hz if rate_hz is not None else controller.config.control_rate_hz
        self.clock = clock
        self.sleep = sleep

    def run(
        self, *, duration_s: float | None = None, max_ticks: int | None = None, realtime: bool = True, keep_results: bool = True
    ) -> RunStats:
        """Run until ``duration_s`` of control time or ``max_ticks`` ticks (at least one must be given)."""
        if duration_s is None and max_ticks is None:
            raise ValueError("give duration_s or max_ticks")
        ticks = max_ticks if max_ticks is not None else round(float(duration_s or 0.0) * self.rate_hz)
        period = 1.0 / self.rate_hz
        stats = RunStats()
        pending: list[ToggleEvent] = []
        last_frame: HandFrame | None = None
        start = self.clock() if realtime else 0.0
        try:
            for k in range(ticks):
                now = k * period
                if realtime:
                    delay = start + now - self.clock()
                    if delay > 0:
                        self.sleep(delay)
                    elif delay < -period:
                        stats.late_ticks += 1
                if self.toggles is not None:
                    pending.extend(self.toggles.poll(now if not realtime else self.clock()))
                frame = self.source.poll(now)
                if frame is not None and frame is not last_frame:
                    last_frame = frame
                    try:
                        result = self.controller.on_frame(frame, pending, received_s=now)
                    except RespilotError as error:  # a frame the pipeline could not take: keep ticking (held)
                        stats.errors.append(f"t={now:.3f}: {error}")
                    else:
                        stats.frames += 1
                        if keep_results:
                            stats.results.append(result)
                    pending = []
                self.sink.write(self.controller.tick(now))
                stats.ticks += 1
        finally:
            self.sink.close()
        return stats
