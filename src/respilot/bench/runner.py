"""``respilot bench``: the registry of benchmarks, the runner and the report.

Each benchmark is a function of a :class:`~respilot.bench.context.BenchContext` that returns a flat dict
with at least ``median_ms``, ``p99_ms``, ``max_ms`` and ``n``; the runner adds machine information and
writes ``{"machine": {...}, "trajectory": {...}, "results": {NAME: {...}}}``. Timings are wall-clock on a
shared machine: compare ratios within one run and quote medians.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from respilot.bench.context import BenchContext
from respilot.bench.loop import LOOP_BENCHMARKS
from respilot.bench.pipeline_cases import PIPELINE_BENCHMARKS
from respilot.bench.retargeting import RETARGETING_BENCHMARKS
from respilot.bench.sim import SIM_BENCHMARKS
from respilot.bench.trajectory import benchmark_trajectory
from respilot.bench.transport import TRANSPORT_BENCHMARKS
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_text_atomic

__all__ = ["BENCHMARKS", "format_report", "machine_info", "run_benchmarks", "write_report"]

BENCHMARKS: dict[str, Callable[[BenchContext], dict[str, Any]]] = {
    **RETARGETING_BENCHMARKS,
    **PIPELINE_BENCHMARKS,
    **LOOP_BENCHMARKS,
    **SIM_BENCHMARKS,
    **TRANSPORT_BENCHMARKS,
}
"""Benchmark name -> function. Names are the keys of the JSON ``results``."""


def _package_version(name: str) -> str:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return "not installed"


def machine_info() -> dict[str, Any]:
    """What the numbers were measured on."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_available": affinity,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "pin": _package_version("pin"),
        "nlopt": _package_version("nlopt"),
        "respilot": _package_version("respilot"),
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def run_benchmarks(
    *,
    names: list[str] | None = None,
    n_frames: int = 2000,
    seed: int = 0,
    hand: RobotHand | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the named benchmarks (all by default) and return the JSON-ready report."""
    selected = list(BENCHMARKS) if not names else names
    unknown = [name for name in selected if name not in BENCHMARKS]
    if unknown:
        from respilot.errors import UnknownNameError

        raise UnknownNameError("benchmark", unknown[0], BENCHMARKS)
    hand = hand if hand is not None else RobotHand.load("allegro_right")
    human = HumanHand()
    t_s, angles = benchmark_trajectory(n_frames, seed, hand=human)
    keypoints = human.keypoints(angles)
    frames = tuple(HandFrame(float(t), a, k) for t, a, k in zip(t_s, angles, keypoints, strict=True))
    context = BenchContext(hand=hand, frames=frames, seed=seed)
    results: dict[str, Any] = {}
    for name in selected:
        if progress is not None:
            progress(name)
        results[name] = BENCHMARKS[name](context)
    return {
        "machine": machine_info(),
        "trajectory": {"n_frames": n_frames, "seed": seed, "rate_hz": 100.0, "hand": hand.name},
        "results": results,
    }


def format_report(report: dict[str, Any]) -> str:
    """A plain-text table of a report."""
    lines: list[str] = [
        f"machine: {report['machine']['cpu']} ({report['machine']['cores_available']} cores), "
        f"python {report['machine']['python']}, pin {report['machine']['pin']}, nlopt {report['machine']['nlopt']}",
        f"trajectory: {report['trajectory']['n_frames']} frames, seed {report['trajectory']['seed']}",
        f"{'name':<18}{'median ms':>11}{'p99 ms':>10}{'max ms':>10}{'n':>7}  extra",
    ]
    for name, result in report["results"].items():
        extra = ", ".join(
            f"{key}={_short(value)}"
            for key, value in result.items()
            if key not in {"median_ms", "p99_ms", "max_ms", "mean_ms", "n", "reference"}
        )
        lines.append(
            f"{name:<18}{result['median_ms']:>11.4f}{result['p99_ms']:>10.4f}{result['max_ms']:>10.4f}{result['n']:>7}  {extra}"
        )
    return "\n".join(lines)


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3g}"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_short(v)}" for k, v in value.items()) + "}"
    return str(value)


def write_report(report: dict[str, Any], path: str | Path) -> None:
    """Write a report as JSON, atomically."""
    write_text_atomic(path, json.dumps(report, indent=2) + "\n")
