"""Soak test of the decoupled control loop: a million frames through it, memory and latency watched over time.

    python benchmarks/soak.py [--frames 1000000] [--rate 1000] [--window 50000] [--json build/soak.json]

The control loop runs on the wall clock at ``--rate`` Hz and a new frame arrives every tick (the benchmark
trajectory, replayed round and round with rising timestamps), so ``--frames`` frames take ``frames / rate``
seconds (about 17 minutes for the defaults). The retargeting worker runs the Res-GP pipeline of the default
synthetic operator in a worker process (as ``respilot teleop --realtime``), with the index constraint
toggled on and off every 2,000 frames; frames it cannot keep up with are dropped (newest frame wins) and
counted. Per window of ``--window`` frames it reports the resident memory (VmRSS) of the control process and
of the worker process, the pipeline's time per frame and how late the control ticks fired (median and p99),
and at the end the drift between the second and the last windows. Not part of CI: it takes minutes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from respilot.bench.trajectory import benchmark_trajectory
from respilot.calibration.fit import calibrate
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import load_pose_library
from respilot.config import ResGPConfig, load_config
from respilot.factory import pipeline_recipe
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_text_atomic
from respilot.io.toggles import ToggleEvent
from respilot.pipeline import Command, Controller, ControllerConfig, LatencyHistogram, LoopRunner, ProcessWorker
from respilot.pipeline.core import PipelineResult


def resident_mb(pid: int | str = "self") -> float:
    """A process's resident set size [MB] (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


class EndlessFrames:
    """A new frame at every poll: the trajectory replayed round and round, timestamps always rising."""

    def __init__(self, frames: list[HandFrame], rate_hz: float) -> None:
        self.frames, self.rate_hz, self.count = frames, rate_hz, 0

    def poll(self, now_s: float) -> HandFrame:
        base = self.frames[self.count % len(self.frames)]
        frame = HandFrame(self.count / self.rate_hz, base.glove_angles_rad, base.keypoints_palm_m)
        self.count += 1
        return frame


class ToggleEvery:
    """Toggles the index constraint every ``frames`` polls (exercises the projection and its warm start)."""

    def __init__(self, source: EndlessFrames, frames: int) -> None:
        self.source, self.frames = source, frames

    def poll(self, now_s: float) -> list[ToggleEvent]:
        return [ToggleEvent(now_s, "index", "soak")] if self.source.count % self.frames == 0 and self.source.count else []

    def close(self) -> None:
        pass


class CountingSink:
    """Checks and counts commands without keeping them (memory must stay flat)."""

    def __init__(self) -> None:
        self.count = 0

    def write(self, command: Command) -> None:
        if not (command.q == command.q).all():
            raise ValueError("non-finite command")
        self.count += 1

    def close(self) -> None:
        pass


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="frames to push through the loop")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate = frame rate [Hz]")
    parser.add_argument("--window", type=int, default=50_000, help="frames per reported window")
    parser.add_argument("--json", type=Path, help="write the report as JSON")
    args = parser.parse_args()

    hand = RobotHand.load("allegro_right")
    library = load_pose_library(hand=hand)
    operator = SyntheticOperator()
    calibration = calibrate(
        operator.calibrate(library),
        hand,
        library,
        operator={"name": operator.name},
        settings=load_config("resgp", expect=ResGPConfig),
    )
    t, angles = benchmark_trajectory(2000, 0)
    keypoints = HumanHand().keypoints(angles)
    source = EndlessFrames([HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)], args.rate)
    worker = ProcessWorker(pipeline_recipe("resgp", hand, calibration=calibration))
    controller = Controller(hand, ControllerConfig(control_rate_hz=args.rate))
    windows = []
    pipeline_ms = LatencyHistogram()
    sink = CountingSink()

    def observe(result: PipelineResult) -> None:
        pipeline_ms.add(result.timings.total_ms)

    runner = LoopRunner(controller, worker, source, sink, toggles=ToggleEvery(source, 2000), rate_hz=args.rate, on_result=observe)
    start = time.perf_counter()
    dropped_before = 0
    try:
        while source.count < args.frames:
            pipeline_ms = LatencyHistogram()
            stats = runner.run(max_ticks=min(args.window, args.frames - source.count), realtime=True, keep_results=False)
            window = {
                "frames_pushed": source.count,
                "elapsed_s": round(time.perf_counter() - start, 1),
                "rss_mb": round(resident_mb(), 1),
                "worker_rss_mb": round(resident_mb(worker.pid or "self"), 1),
                "processed": stats.frames,
                "dropped": worker.dropped_frames - dropped_before,
                "pipeline_median_ms": round(pipeline_ms.percentile(50), 3),
                "pipeline_p99_ms": round(pipeline_ms.percentile(99), 3),
                "tick_late_median_ms": round(stats.tick_late.percentile(50), 3),
                "tick_late_p99_ms": round(stats.tick_late.percentile(99), 3),
                "errors": stats.error_count,
            }
            dropped_before = worker.dropped_frames
            windows.append(window)
            print(json.dumps(window), flush=True)
    finally:
        worker.close()
    first, last = windows[min(1, len(windows) - 1)], windows[-1]  # the first window includes warm-up
    report = {
        "frames": source.count,
        "rate_hz": args.rate,
        "commands": sink.count,
        "processed": sum(w["processed"] for w in windows),
        "dropped": worker.dropped_frames,
        "rss_growth_mb": round(last["rss_mb"] - first["rss_mb"], 1),
        "worker_rss_growth_mb": round(last["worker_rss_mb"] - first["worker_rss_mb"], 1),
        "pipeline_median_drift_ms": round(last["pipeline_median_ms"] - first["pipeline_median_ms"], 3),
        "tick_late_p99_drift_ms": round(last["tick_late_p99_ms"] - first["tick_late_p99_ms"], 3),
        "windows": windows,
    }
    print(json.dumps({k: v for k, v in report.items() if k != "windows"}, indent=1))
    if args.json:
        write_text_atomic(args.json, json.dumps(report, indent=1) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
