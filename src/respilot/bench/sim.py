"""Benchmark ``sim``: the whole stack in the loop on a task scene, simulated seconds per wall second.

Res-GP (with the task script's constraints) in the loop, 300 Hz control, 1.2 kHz physics, an object in
contact with the hand (the Rot V cube on the palm), all in this one process and thread (the inline
worker: one core). ``realtime_factor`` is simulated time over wall time for the whole run (frames,
retargeting, filter, PD, physics, trace); the ``*_ms`` figures are per control tick.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from respilot.bench.context import BenchContext

__all__ = ["SIM_BENCHMARKS", "bench_sim"]

SIM_TASK = "rot_v"


def bench_sim(context: BenchContext) -> dict[str, Any]:
    from respilot.sim.run import run_task, task_calibration, task_pipeline
    from respilot.sim.tasks import get_task

    hand = context.hand
    calibration = task_calibration(hand)
    task = get_task(SIM_TASK)
    stamps: list[float] = []
    in_contact: list[bool] = []

    def observe(simulation: Any, command: Any) -> None:
        stamps.append(time.perf_counter())
        in_contact.append(simulation.data.ncon > 0)

    run = run_task(task, task_pipeline("resgp", hand, calibration), method="resgp", observers=[observe])
    ticks_ms = np.diff(np.array(stamps)) * 1e3
    return {
        "median_ms": float(np.median(ticks_ms)),
        "p99_ms": float(np.percentile(ticks_ms, 99)),
        "max_ms": float(ticks_ms.max()),
        "mean_ms": float(ticks_ms.mean()),
        "n": int(ticks_ms.size),
        "realtime_factor": run.realtime_factor,
        "simulated_s": run.simulated_s,
        "wall_s": run.wall_s,
        "task": SIM_TASK,
        "score": run.score.score,
        "contact_share": float(np.mean(in_contact)),
    }


SIM_BENCHMARKS = {"sim": bench_sim}
