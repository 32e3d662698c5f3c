"""What every benchmark gets (the hand, the frames, a cache) and the statistics they report."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.frames import HandFrame
from respilot.hands.robot import RobotHand

__all__ = ["BenchContext", "latency_stats", "operator_calibration"]


@dataclass(frozen=True)
class BenchContext:
    """What every benchmark gets: the hand, the frames (glove angles and keypoints) and their seed."""

    hand: RobotHand
    frames: tuple[HandFrame, ...]
    seed: int
    reference_tolerance: float = 1e-12
    cache: dict[str, Any] = field(default_factory=dict)


def latency_stats(times_ms: NDArray[np.float64] | list[float]) -> dict[str, float | int]:
    """Median, p99, max and mean of per-frame times [ms]."""
    times = np.asarray(times_ms, dtype=np.float64)
    return {
        "median_ms": float(np.median(times)),
        "p99_ms": float(np.percentile(times, 99)),
        "max_ms": float(np.max(times)),
        "mean_ms": float(np.mean(times)),
        "n": int(times.size),
    }


def operator_calibration(context: BenchContext, preset: str = "resgp") -> Any:
    """The default synthetic operator's calibration with a Res-GP preset (made once per run and preset)."""
    key = f"calibration:{preset}"
    if key not in context.cache:
        from respilot.calibration.fit import calibrate
        from respilot.calibration.operator import SyntheticOperator
        from respilot.calibration.poses import load_pose_library
        from respilot.config import ResGPConfig, load_config

        library = load_pose_library(hand=context.hand)
        operator = SyntheticOperator()
        samples = operator.calibrate(library)
        context.cache["samples"] = samples
        settings = load_config(preset, expect=ResGPConfig)
        context.cache[key] = calibrate(
            samples, context.hand, library, operator={"name": operator.name}, settings=settings, direct_gp=False
        )
    return context.cache[key]
