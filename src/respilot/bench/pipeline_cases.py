"""Benchmarks of Algorithm 2 per frame (Res-GP + constraint projection) and of each of its stages."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.bench.context import BenchContext, latency_stats, operator_calibration

__all__ = ["PIPELINE_BENCHMARKS", "PIPELINE_CASES", "STAGES"]

PIPELINE_CASES: dict[str, tuple[str, ...]] = {
    "pipeline_unconstrained": (),
    "pipeline_index": ("index",),
    "pipeline_index_middle": ("index", "middle"),
}
STAGES = ("toggles_ms", "base_ms", "residual_ms", "constraint_ms")


def _pipeline_run(context: BenchContext, name: str) -> dict[str, Any]:
    """Algorithm 2 per frame (Res-GP + constraints) with a fixed R_c; cached per case."""
    key = f"pipeline:{name}"
    if key not in context.cache:
        from respilot.constraints import ConstraintConfig, ConstraintProjector
        from respilot.factory import build_pipeline, build_retargeter

        constrained = PIPELINE_CASES[name]
        retargeter = build_retargeter("resgp", context.hand, calibration=operator_calibration(context))
        pipeline = build_pipeline(retargeter, constrained=constrained)
        for frame in context.frames[:100]:
            pipeline.compute_desired_q(frame)
        pipeline.reset()
        n = len(context.frames)
        total, stages, residual, excess = np.empty(n), np.empty((n, len(STAGES))), np.empty(n), np.zeros(n)
        statuses: dict[str, int] = {}
        clock = time.perf_counter
        reference = ConstraintProjector(context.hand, ConstraintConfig(ftol_rel=1e-12, xtol_rel=0.0, max_evals=5000))
        previous: NDArray[np.float64] | None = None
        results: list[tuple[Any, NDArray[np.float64] | None]] = []
        for i, frame in enumerate(context.frames):
            begin = clock()
            result = pipeline.compute_desired_q(frame)
            total[i] = (clock() - begin) * 1e3
            stages[i] = [getattr(result.timings, stage) for stage in STAGES]
            residual[i] = result.constraint_residual_m
            statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
            results.append((result, previous))
            previous = result.q_c
        if constrained:
            # q_c against a tight-tolerance solve of the same projection from the same warm start.
            for i, (result, warm) in enumerate(results):
                tight = reference.solve(result.q_d, constrained, warm)
                excess[i] = float(np.sum((result.q_c - result.q_d) ** 2)) - tight.cost
        context.cache[key] = {"total": total, "stages": stages, "residual": residual, "statuses": statuses, "excess": excess}
    return context.cache[key]


def _pipeline_bench(name: str) -> Callable[[BenchContext], dict[str, Any]]:
    def bench(context: BenchContext) -> dict[str, Any]:
        run = _pipeline_run(context, name)
        return {
            **latency_stats(run["total"]),
            "constrained": list(PIPELINE_CASES[name]),
            "stage_median_ms": {
                stage.removesuffix("_ms"): float(np.median(run["stages"][:, i])) for i, stage in enumerate(STAGES)
            },
            "constraint_residual_max_m": float(np.max(run["residual"])),
            "constraint_cost_excess_max": float(np.max(run["excess"])),
            "statuses": run["statuses"],
        }

    bench.__doc__ = f"Full pipeline per frame (Res-GP + constraint projection), R_c = {PIPELINE_CASES[name] or '{}'}."
    return bench


def _stage_bench(case: str, stage: str) -> Callable[[BenchContext], dict[str, Any]]:
    def bench(context: BenchContext) -> dict[str, Any]:
        run = _pipeline_run(context, case)
        return {**latency_stats(run["stages"][:, STAGES.index(stage)]), "pipeline": case}

    bench.__doc__ = f"The {stage.removesuffix('_ms')} stage of {case}."
    return bench


PIPELINE_BENCHMARKS: dict[str, Callable[[BenchContext], dict[str, Any]]] = {
    **{name: _pipeline_bench(name) for name in PIPELINE_CASES},
    "stage_hkvm": _stage_bench("pipeline_unconstrained", "base_ms"),
    "stage_residual_gp": _stage_bench("pipeline_unconstrained", "residual_ms"),
    "stage_toggles": _stage_bench("pipeline_unconstrained", "toggles_ms"),
    "stage_constraint_unconstrained": _stage_bench("pipeline_unconstrained", "constraint_ms"),
    "stage_constraint_index": _stage_bench("pipeline_index", "constraint_ms"),
    "stage_constraint_index_middle": _stage_bench("pipeline_index_middle", "constraint_ms"),
}
