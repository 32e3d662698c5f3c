"""Benchmark ``transport``: glove message to published command, through the teleop loop, two processes.

A glove process (spawned) publishes the benchmark frames at 120 Hz on ``respilot/bench/hand_frame``. This
process runs what ``respilot teleop --source zenoh --publish`` runs: a
:class:`~respilot.transport.sources.ZenohFrameSource`, the :class:`~respilot.pipeline.loop.LoopRunner` at
300 Hz in its responsive mode (it wakes when a frame arrives and ticks when the result is ready), the
retargeting worker (Res-GP of the default synthetic operator, the constraint projection, the index finger
constrained for the second half of the run), the 300 Hz filter and a
:class:`~respilot.transport.sinks.ZenohCommandSink`, whose commands carry the frame's sequence number and
send time. Latencies, per frame, to the first command that carries it:

* ``median_ms`` / ``p99_ms``: glove message sent -> command published (the sender's and this process's
  ``time.time()``, one system clock);
* ``round_trip_median_ms`` / ``round_trip_p99_ms``: glove message sent -> command received back at the glove
  (both on the glove's clock; one more hop);
* ``free_median_ms`` / ``constrained_median_ms``: the frames without and with the index constraint (the
  projection, an SLSQP solve, is most of the difference);
* ``grid_*``: the same with the loop on its fixed 300 Hz grid (``responsive=False``), for comparison.

The peers talk over tcp/127.0.0.1 with scouting off. A frame that arrives while the worker is busy replaces
the one waiting (``skipped_frames``).
"""

from __future__ import annotations

import functools
import multiprocessing
import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.bench.context import BenchContext, latency_stats

__all__ = ["TRANSPORT_BENCHMARKS", "bench_transport"]

RATE_HZ = 120.0
N_FRAMES = 600  # 5 s at 120 Hz
ROBOT = "bench"
TIMEOUT_S = 60.0


def _glove(port: int, angles: NDArray[np.float64], keypoints: NDArray[np.float64], rate_hz: float, conn: Any) -> None:
    """The glove process: publish the frames at ``rate_hz``, time each command that comes back."""
    from respilot.frames import HandFrame
    from respilot.transport.keys import command_key
    from respilot.transport.messages import CommandMessage, decode_message
    from respilot.transport.session import loopback_options, open_session
    from respilot.transport.sinks import ZenohFramePublisher, wait_for_subscribers

    session = open_session(loopback_options(port, listen=False))
    latencies_ms: list[float] = []
    seqs: list[int] = []
    lock = threading.Lock()

    def on_command(sample: Any) -> None:
        received_s = time.time()
        message = decode_message(sample.payload.to_bytes(), CommandMessage, command_key(ROBOT))
        with lock:
            latencies_ms.append((received_s - message.frame_sent_s) * 1e3)
            seqs.append(message.frame_seq)

    try:
        subscriber = session.declare_subscriber(command_key(ROBOT), on_command)
        publisher = ZenohFramePublisher(session, ROBOT)
        if not wait_for_subscribers(publisher.publisher, TIMEOUT_S):
            conn.send({"error": "no frame subscriber"})
            return
        frames = [HandFrame(i / rate_hz, a, k) for i, (a, k) in enumerate(zip(angles, keypoints, strict=True))]
        start = time.monotonic()
        late = 0
        for k, frame in enumerate(frames):
            delay = start + k / rate_hz - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -1.0 / rate_hz:
                late += 1
            publisher.publish(frame)
        time.sleep(0.5)  # the last commands
        subscriber.undeclare()
        with lock:
            conn.send({"latencies_ms": list(latencies_ms), "frame_seqs": list(seqs), "sent": publisher.sent, "late_sends": late})
    finally:
        session.close()


def _host_run(context: BenchContext, worker_kind: str, responsive: bool) -> dict[str, Any]:
    """One two-process run; the latencies of every frame that reached a command."""
    from respilot.bench.context import operator_calibration
    from respilot.io.toggles import ScriptedToggles, ToggleEvent
    from respilot.pipeline import Controller, LoopRunner, ProcessWorker, ThreadedWorker
    from respilot.pipeline.controller import Command
    from respilot.transport.session import free_tcp_port, loopback_options, open_session
    from respilot.transport.sinks import ZenohCommandSink, frame_origin_from
    from respilot.transport.sources import ZenohFrameSource

    hand = context.hand
    calibration = operator_calibration(context)
    frames = [context.frames[i % len(context.frames)] for i in range(N_FRAMES)]
    angles = np.stack([f.glove_angles_rad for f in frames])  # type: ignore[misc]
    keypoints = np.stack([f.keypoints_palm_m for f in frames])  # type: ignore[misc]
    recipe = functools.partial(_pipeline, hand, calibration)
    worker: Any = ProcessWorker(recipe) if worker_kind == "process" else ThreadedWorker(recipe())
    if worker_kind == "thread":
        for frame in frames[:5]:  # warm the solver's caches and imports
            worker.pipeline.compute_desired_q(frame)
        worker.pipeline.reset()
    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    source = ZenohFrameSource(session, ROBOT)
    controller = Controller(hand)
    published: dict[int, float] = {}
    constrained: dict[int, bool] = {}

    class _Timed(ZenohCommandSink):
        def write(self, command: Command, *, frame_seq: int | None = None, frame_sent_s: float | None = None) -> None:
            super().write(command)
            origin = self.frame_origin(command) if self.frame_origin is not None else None
            if origin is not None and origin[0] not in published:
                published[origin[0]] = time.time() - origin[1]
                constrained[origin[0]] = bool(command.constrained)

    sink = _Timed(session, ROBOT, hand.joint_names, frame_origin=frame_origin_from(controller, source))
    half_s = 0.5 * N_FRAMES / RATE_HZ
    toggles = ScriptedToggles([ToggleEvent(half_s, "index", "bench")])  # the constraint on for the second half
    spawn = multiprocessing.get_context("spawn")
    parent_end, child_end = spawn.Pipe()
    glove = spawn.Process(target=_glove, args=(port, angles, keypoints, RATE_HZ, child_end), daemon=True)
    runner = LoopRunner(controller, worker, source, sink, toggles=toggles)
    glove.start()
    try:
        stats = runner.run(duration_s=N_FRAMES / RATE_HZ + 3.0, realtime=True, responsive=responsive, keep_results=True)
        if not parent_end.poll(TIMEOUT_S):
            raise RuntimeError("the glove process did not report within the time limit")
        report = parent_end.recv()
    finally:
        worker.close()
        source.close()
        session.close()
        glove.join(10.0)
        if glove.is_alive():
            glove.kill()
    if "error" in report:
        raise RuntimeError(f"transport benchmark: {report['error']}")
    first_back: dict[int, float] = {}
    for seq, latency_ms in zip(report["frame_seqs"], report["latencies_ms"], strict=True):
        if seq >= 0 and np.isfinite(latency_ms):  # commands before the first frame carry no frame
            first_back.setdefault(seq, latency_ms)
    return {
        "one_way_ms": np.array(list(published.values())) * 1e3,
        "one_way_constrained": np.array([constrained[seq] for seq in published]),
        "round_trip_ms": np.array(list(first_back.values())),
        "pipeline_ms": np.array([r.timings.total_ms for r in stats.results]),
        "constrained_frames": sum(1 for r in stats.results if r.constrained),
        "sent": int(report["sent"]),
        "received": source.received,
        "handled": stats.frames,
        "late_sends": int(report["late_sends"]),
        "malformed": source.malformed,
        "ticks": stats.ticks,
    }


def _pipeline(hand: Any, calibration: Any) -> Any:
    from respilot.factory import build_pipeline, build_retargeter

    return build_pipeline(build_retargeter("resgp", hand, calibration=calibration))


def bench_transport(context: BenchContext, worker: str = "process") -> dict[str, Any]:
    if any(f.glove_angles_rad is None or f.keypoints_palm_m is None for f in context.frames):
        raise ValueError("the transport benchmark needs frames with glove angles and keypoints")
    live = _host_run(context, worker, responsive=True)
    grid = _host_run(context, worker, responsive=False)
    if live["one_way_ms"].size == 0 or live["round_trip_ms"].size == 0:
        raise RuntimeError("transport benchmark: no command came back")
    stats = latency_stats(live["one_way_ms"])
    trip = latency_stats(live["round_trip_ms"])
    return {
        **stats,
        "round_trip_median_ms": trip["median_ms"],
        "round_trip_p99_ms": trip["p99_ms"],
        "free_median_ms": float(np.median(live["one_way_ms"][~live["one_way_constrained"]])),
        "constrained_median_ms": float(np.median(live["one_way_ms"][live["one_way_constrained"]])),
        "grid_median_ms": float(np.median(grid["one_way_ms"])),
        "grid_p99_ms": float(np.percentile(grid["one_way_ms"], 99)),
        "pipeline_median_ms": float(np.median(live["pipeline_ms"])),
        "pipeline_p99_ms": float(np.percentile(live["pipeline_ms"], 99)),
        "rate_hz": RATE_HZ,
        "frames_sent": live["sent"],
        "frames_received": live["received"],
        "frames_with_command": int(stats["n"]),
        "constrained_frames": live["constrained_frames"],
        "skipped_frames": live["received"] - live["handled"],
        "late_sends": live["late_sends"],
        "malformed": live["malformed"],
        "clock": "time.time() (one system clock: sender and host on this machine)",
        "method": "resgp + constraint projection",
        "worker": worker,
        "loop": "LoopRunner responsive at 300 Hz (grid_*: the fixed grid)",
    }


TRANSPORT_BENCHMARKS = {"transport": bench_transport}
