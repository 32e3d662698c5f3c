"""Benchmark ``transport``: glove to command and back over Zenoh, two processes on this machine.

A glove process (spawned) publishes the benchmark frames at 120 Hz on ``respilot/bench/hand_frame``; this
process receives each (:class:`~respilot.transport.sources.ZenohFrameSource`), runs a minimal pipeline
(HKVM and the constraint projection, ``build_pipeline(build_retargeter("hkvm", hand))``) on the newest
frame and publishes the command (:class:`~respilot.transport.sinks.ZenohCommandSink`), which echoes the
frame's send time; the glove process receives the command and takes the latency as its receipt time
minus that send time. Both times are the glove process's own ``time.time()``, so no clock is shared
across processes. The peers talk over tcp/127.0.0.1 with scouting off. ``*_ms`` are the end-to-end
latencies (two hops, decode, pipeline, encode); ``pipeline_median_ms`` is the pipeline's share. A frame
that arrives while the pipeline is busy replaces the one waiting (``skipped_frames``).
"""

from __future__ import annotations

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


def bench_transport(context: BenchContext) -> dict[str, Any]:
    from respilot.factory import build_pipeline, build_retargeter
    from respilot.pipeline.controller import Command
    from respilot.transport.session import free_tcp_port, loopback_options, open_session
    from respilot.transport.sinks import ZenohCommandSink
    from respilot.transport.sources import ZenohFrameSource

    hand = context.hand
    pipeline = build_pipeline(build_retargeter("hkvm", hand))
    frames = [context.frames[i % len(context.frames)] for i in range(N_FRAMES)]
    if any(f.glove_angles_rad is None or f.keypoints_palm_m is None for f in frames):
        raise ValueError("the transport benchmark needs frames with glove angles and keypoints")
    angles = np.stack([f.glove_angles_rad for f in frames])  # type: ignore[misc]
    keypoints = np.stack([f.keypoints_palm_m for f in frames])  # type: ignore[misc]
    for frame in frames[:5]:  # warm the solver's caches and imports
        pipeline.compute_desired_q(frame)
    pipeline.reset()

    port = free_tcp_port()
    session = open_session(loopback_options(port, listen=True))
    arrived = threading.Event()
    source = ZenohFrameSource(session, ROBOT, on_frame=lambda _: arrived.set())
    sink = ZenohCommandSink(session, ROBOT, hand.joint_names)
    spawn = multiprocessing.get_context("spawn")
    parent_end, child_end = spawn.Pipe()
    glove = spawn.Process(target=_glove, args=(port, angles, keypoints, RATE_HZ, child_end), daemon=True)
    pipeline_ms: list[float] = []
    handled, last_seq = 0, -1
    glove.start()
    try:
        deadline = time.monotonic() + TIMEOUT_S + N_FRAMES / RATE_HZ
        while not parent_end.poll() and time.monotonic() < deadline:
            if not arrived.wait(0.05):
                continue
            arrived.clear()
            received = source.latest
            if received is None or received.seq == last_seq:
                continue
            start = time.perf_counter()
            result = pipeline.compute_desired_q(received.frame)
            command = Command(time.monotonic(), result.q_c, result.status, result.message, result.q_c, result.constrained)
            sink.write(command, frame_seq=received.seq, frame_sent_s=received.t_sent_s)
            pipeline_ms.append((time.perf_counter() - start) * 1e3)
            handled += 1
            last_seq = received.seq
        if not parent_end.poll(5.0):
            raise RuntimeError("the glove process did not report within the time limit")
        report = parent_end.recv()
    finally:
        sink.close()
        source.close()
        session.close()
        glove.join(10.0)
        if glove.is_alive():
            glove.kill()
    if "error" in report:
        raise RuntimeError(f"transport benchmark: {report['error']}")
    latencies = np.asarray(report["latencies_ms"], dtype=np.float64)
    if latencies.size == 0:
        raise RuntimeError("transport benchmark: no command came back")
    return {
        **latency_stats(latencies),
        "pipeline_median_ms": float(np.median(pipeline_ms)),
        "rate_hz": RATE_HZ,
        "frames_sent": int(report["sent"]),
        "frames_received": source.received,
        "commands_returned": int(latencies.size),
        "skipped_frames": source.received - handled,
        "late_sends": int(report["late_sends"]),
        "malformed": source.malformed,
        "clock": "time.time() of the glove process (send and receipt both there)",
        "method": "hkvm",
    }


TRANSPORT_BENCHMARKS = {"transport": bench_transport}
