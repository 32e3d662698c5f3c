"""What the live view costs the control loop: the time of its callbacks and the lateness of the ticks.

    python benchmarks/view_latency.py [--seconds 10] [--rate 300] [--no-browser] [--json build/view_latency.json]

The control loop runs on the wall clock at ``--rate`` Hz with HKVM and the constraint projection in a worker
process (as ``respilot teleop --realtime``), on the benchmark trajectory's frames at their own timing. It runs
twice: without the view, then with a :class:`~respilot.view.LiveView` as its ``on_frame`` / ``on_result``
callbacks and one of its command sinks, with a headless Chromium showing the page (unless ``--no-browser``),
so the view's thread really pushes to a browser at 30 Hz. Reported: each callback's call time (median,
p99, max) and, for both runs, how late the ticks fired (median, p99). Not part of CI.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from respilot.bench.trajectory import benchmark_trajectory
from respilot.factory import pipeline_recipe
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.pipeline import Controller, ControllerConfig, FanOutSink, InMemorySink, LoopRunner, ProcessWorker, RecordedFrames
from respilot.transport.session import free_tcp_port

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1280,720",
)


class Timed:
    """Calls ``function`` and keeps how long each call took [ms]."""

    def __init__(self, function: Callable[[Any], None]) -> None:
        self.function = function
        self.ms: list[float] = []

    def __call__(self, value: Any) -> None:
        start = time.perf_counter()
        self.function(value)
        self.ms.append((time.perf_counter() - start) * 1e3)


class TimedSink:
    def __init__(self, sink: Any) -> None:
        self.sink = sink
        self.write = Timed(sink.write)

    def close(self) -> None:
        self.sink.close()


def summary(values_ms: list[float]) -> dict[str, float]:
    values = np.asarray(values_ms)
    return {
        "n": len(values),
        "median_ms": float(np.median(values)),
        "p99_ms": float(np.percentile(values, 99)),
        "max_ms": float(values.max()),
    }


def run(hand: RobotHand, frames: list[HandFrame], seconds: float, rate_hz: float, view: Any) -> dict[str, Any]:
    worker = ProcessWorker(pipeline_recipe("hkvm", hand))
    try:
        commands = InMemorySink()
        on_frame = on_result = sink = None
        if view is not None:
            on_frame, on_result, sink = Timed(view.on_frame), Timed(view.on_result), TimedSink(view)
        runner = LoopRunner(
            Controller(hand, ControllerConfig(control_rate_hz=rate_hz)),
            worker,
            RecordedFrames(frames),
            commands if sink is None else FanOutSink(commands, sink),
            on_frame=on_frame,
            on_result=on_result,
        )
        stats = runner.run(duration_s=seconds, realtime=True)
    finally:
        worker.close()
    result: dict[str, Any] = {
        "ticks": stats.ticks,
        "frames": stats.frames,
        "tick_late_median_ms": stats.tick_late.percentile(50),
        "tick_late_p99_ms": stats.tick_late.percentile(99),
        "late_ticks": stats.late_ticks,
    }
    if view is not None:
        assert on_frame is not None and on_result is not None and sink is not None
        result |= {"on_frame": summary(on_frame.ms), "on_result": summary(on_result.ms), "write": summary(sink.write.ms)}
        result["pushes"], result["clients"], result["view_errors"] = view.pushes, view.client_count(), view.errors
        result["push_median_ms"], result["push_p99_ms"] = view.push_ms.percentile(50), view.push_ms.percentile(99)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=300.0)
    parser.add_argument("--no-browser", action="store_true")
    parser.add_argument("--browser-nice", type=int, default=0, help="run the browser at this niceness (19: lowest priority)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    from respilot.view import LiveView

    hand = RobotHand.load("allegro_right")
    n = int(args.seconds * 120) + 10
    t, angles = benchmark_trajectory(n, seed=1)
    keypoints = HumanHand().keypoints(angles)
    frames = [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, keypoints, strict=True)]
    report: dict[str, Any] = {
        "seconds": args.seconds,
        "rate_hz": args.rate,
        "without_view": run(hand, frames, args.seconds, args.rate, None),
    }
    view = LiveView(hand, port=free_tcp_port(), host="127.0.0.1")
    browser, profile = None, None
    try:
        chromium = shutil.which("chromium")
        if chromium and not args.no_browser:
            profile = tempfile.mkdtemp(prefix="respilot-chromium-")
            browser = subprocess.Popen(
                [
                    *(["nice", "-n", str(args.browser_nice)] if args.browser_nice else []),
                    chromium,
                    *CHROMIUM_FLAGS,
                    f"--user-data-dir={profile}",
                    view.url,
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            deadline = time.monotonic() + 60
            while view.client_count() == 0 and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(3.0)  # let the page load its scene before measuring
        report["with_view"] = run(hand, frames, args.seconds, args.rate, view)
    finally:
        view.stop()
        if browser is not None:
            browser.terminate()
            browser.wait(timeout=10)
        if profile is not None:
            shutil.rmtree(profile, ignore_errors=True)
    print(json.dumps(report, indent=2))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
