"""Benchmark of the decoupled control loop on the wall clock with a solver that stalls now and then.

``loop_slow_solver``: 10 s at 300 Hz, frames at 100 Hz (the benchmark trajectory), the Res-GP pipeline,
and every tenth frame's retargeting stalls 50 ms more (a busy wait in Python, which holds the interpreter
lock as a slow solve does). It reports how late the control ticks fired and how many frames the worker
dropped, with the pipeline in a worker process (the default for a live loop); the same run with the
pipeline on a worker thread (sharing the interpreter lock) and inside the tick (the inline worker) shows
what each buys.
"""

from __future__ import annotations

import time
from typing import Any

from respilot.bench.context import BenchContext, operator_calibration
from respilot.frames import HandFrame
from respilot.retarget.base import Retargeter, RetargetResult

__all__ = ["LOOP_BENCHMARKS", "StallingRetargeter"]

DURATION_S = 10.0
RATE_HZ = 300.0
STALL_EVERY = 10
STALL_S = 0.05


class StallingRetargeter(Retargeter):
    """Another retargeter whose every ``every``-th frame takes ``stall_s`` longer (busy, holding the GIL)."""

    def __init__(self, inner: Retargeter, *, every: int = STALL_EVERY, stall_s: float = STALL_S) -> None:
        super().__init__(inner.hand, inner.config)
        self.inner, self.every, self.stall_s = inner, every, stall_s
        self.name = inner.name
        self.needs_glove_angles = inner.needs_glove_angles  # type: ignore[misc]
        self.frames = 0
        self.stalls = 0

    def reset(self) -> None:
        self.inner.reset()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        self.frames += 1
        if self.frames % self.every == 0:
            self.stalls += 1
            end = time.perf_counter() + self.stall_s
            while time.perf_counter() < end:
                pass
        return self.inner.retarget(frame)


def stalling_pipeline(hand: Any, calibration: Any) -> Any:
    """The benchmark's pipeline: Res-GP whose every tenth frame stalls (a picklable recipe for the worker process)."""
    from respilot.factory import build_pipeline, build_retargeter

    return build_pipeline(StallingRetargeter(build_retargeter("resgp", hand, calibration=calibration)))


def _run(context: BenchContext, *, worker_kind: str) -> dict[str, Any]:
    import functools

    from respilot.pipeline import (
        Controller,
        ControllerConfig,
        InlineWorker,
        InMemorySink,
        LoopRunner,
        ProcessWorker,
        RecordedFrames,
        ThreadedWorker,
    )

    calibration = operator_calibration(context)
    worker: Any
    if worker_kind == "process":
        worker = ProcessWorker(functools.partial(stalling_pipeline, context.hand, calibration))
    else:
        pipeline = stalling_pipeline(context.hand, calibration)
        worker = ThreadedWorker(pipeline) if worker_kind == "thread" else InlineWorker(pipeline)
    controller = Controller(context.hand, ControllerConfig(control_rate_hz=RATE_HZ))
    runner = LoopRunner(controller, worker, RecordedFrames(list(context.frames)), InMemorySink())
    try:
        stats = runner.run(duration_s=DURATION_S, realtime=True, keep_results=False)
    finally:
        worker.close()
    return {
        "ticks": stats.ticks,
        "tick_late_median_ms": stats.tick_late.percentile(50),
        "tick_late_p99_ms": stats.tick_late.percentile(99),
        "tick_late_max_ms": stats.tick_late.max_ms,
        "late_ticks": stats.late_ticks,
        "submitted_frames": stats.submitted_frames,
        "processed_frames": stats.frames,
        "dropped_frames": stats.dropped_frames,
        "errors": stats.error_count,
        "latency": stats.tick_late.summary(),
    }


def bench_loop_slow_solver(context: BenchContext) -> dict[str, Any]:
    """The control loop on the wall clock, 10 s at 300 Hz, every tenth frame's solve stalling 50 ms."""
    process = _run(context, worker_kind="process")
    thread = _run(context, worker_kind="thread")
    inline = _run(context, worker_kind="inline")
    latency = process.pop("latency")
    return {
        **latency,
        **process,
        "worker": "process",
        "duration_s": DURATION_S,
        "rate_hz": RATE_HZ,
        "stall": f"every {STALL_EVERY}th frame +{1e3 * STALL_S:g} ms",
        "thread_tick_late_p99_ms": thread["tick_late_p99_ms"],
        "thread_late_ticks": thread["late_ticks"],
        "thread_dropped_frames": thread["dropped_frames"],
        "inline_tick_late_p99_ms": inline["tick_late_p99_ms"],
        "inline_late_ticks": inline["late_ticks"],
        "unit": "median_ms / p99_ms / max_ms: how late the control ticks fired (worker process)",
    }


LOOP_BENCHMARKS = {"loop_slow_solver": bench_loop_slow_solver}
