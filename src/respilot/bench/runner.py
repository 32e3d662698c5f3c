"""``respilot bench``: per-frame timings and solution quality of respilot's retargeters.

Each benchmark is a function that returns a flat dict with at least ``median_ms``, ``p99_ms``,
``max_ms`` and ``n``; the runner adds machine information and writes
``{"machine": {...}, "results": {NAME: {...}}}``. Later capabilities register more names in
:data:`BENCHMARKS`; the file shape stays the same. Timings are wall-clock on a shared machine: compare
ratios within one run and quote medians.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.bench.trajectory import benchmark_trajectory
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.io.atomic import write_atomic, write_text_atomic
from respilot.optim import SlsqpSolver
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter


@dataclass(frozen=True)
class BenchContext:
    """What every benchmark gets: the hand, the frames and their seed."""

    hand: RobotHand
    frames: tuple[HandFrame, ...]
    seed: int
    reference_tolerance: float = 1e-12
    cache: dict[str, Any] = field(default_factory=dict)


def latency_stats(times_ms: NDArray[np.float64] | list[float]) -> dict[str, float | int]:
    """Median, p99 and max of per-frame times [ms]."""
    times = np.asarray(times_ms, dtype=np.float64)
    return {
        "median_ms": float(np.median(times)),
        "p99_ms": float(np.percentile(times, 99)),
        "max_ms": float(np.max(times)),
        "mean_ms": float(np.mean(times)),
        "n": int(times.size),
    }


def _bench_hkvm_solver(context: BenchContext, solver: str) -> dict[str, Any]:
    config = HKVMConfig.from_preset("hkvm").with_(solver=solver)
    retargeter = HKVMRetargeter(context.hand, config)
    for frame in context.frames[:100]:  # warm caches and the interpreter, then start from scratch
        retargeter.retarget(frame)
    retargeter.reset()

    n = len(context.frames)
    times_ms = np.empty(n)
    evals = np.empty(n, dtype=np.int64)
    costs = np.empty(n)
    starts = np.empty((n, context.hand.n_joints))
    statuses: dict[str, int] = {}
    clock = time.perf_counter
    for i, frame in enumerate(context.frames):
        starts[i] = retargeter.previous_q
        begin = clock()
        result = retargeter.retarget(frame)
        times_ms[i] = (clock() - begin) * 1e3
        evals[i] = result.n_evals
        costs[i] = result.cost
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1

    # Reference: the same problem from the same warm start, solved by SLSQP to a tight tolerance.
    reference = SlsqpSolver(
        context.hand.lower_rad,
        context.hand.upper_rad,
        ftol_rel=context.reference_tolerance,
        xtol_rel=0.0,
        max_evals=5000,
    )
    reference_retargeter = HKVMRetargeter(context.hand, config.with_(time_budget_ms=None))
    excess = np.empty(n)
    for i, frame in enumerate(context.frames):
        vectors = reference_retargeter.vectors.human(reference_retargeter.human_keypoints(frame))
        report = reference_retargeter.solve(vectors, starts[i], slsqp=reference)
        excess[i] = costs[i] - report.value
    return {
        **latency_stats(times_ms),
        "evals_median": float(np.median(evals)),
        "evals_p99": float(np.percentile(evals, 99)),
        "cost_median": float(np.median(costs)),
        "excess_cost_median": float(np.median(excess)),
        "excess_cost_max": float(np.max(excess)),
        "excess_cost_min": float(np.min(excess)),
        "reference": f"NLopt LD_SLSQP ftol_rel={context.reference_tolerance:g} from the same warm start",
        "solver": solver,
        "statuses": statuses,
    }


def bench_hkvm(context: BenchContext) -> dict[str, Any]:
    """HKVM per frame with the default (projected Newton) solver."""
    return _bench_hkvm_solver(context, "newton")


def bench_hkvm_slsqp(context: BenchContext) -> dict[str, Any]:
    """HKVM per frame with the paper's solver (NLopt SLSQP, preset tolerances)."""
    return _bench_hkvm_solver(context, "slsqp")


def _operator_calibration(context: BenchContext) -> Any:
    """The default synthetic operator's calibration (made once per run, shared by the GP benchmarks)."""
    if context.cache.get("calibration") is None:
        from respilot.calibration.fit import calibrate
        from respilot.calibration.operator import SyntheticOperator
        from respilot.calibration.poses import load_pose_library

        library = load_pose_library(hand=context.hand)
        operator = SyntheticOperator()
        samples = operator.calibrate(library)
        context.cache["library"] = library
        context.cache["samples"] = samples
        context.cache["calibration"] = calibrate(
            samples, context.hand, library, operator={"name": operator.name}, direct_gp=False
        )
    return context.cache["calibration"]


def bench_gp_inference_4f(context: BenchContext) -> dict[str, Any]:
    """Posterior means of the four finger GPs (one fused evaluation) per frame."""
    from respilot.retarget.finger_gps import FingerGPSet

    gps = FingerGPSet(context.hand, _operator_calibration(context).residual)
    angles = [frame.glove_angles_rad for frame in context.frames if frame.glove_angles_rad is not None]
    for a in angles[:100]:
        gps.predict(a)
    times_ms = np.empty(len(angles))
    clock = time.perf_counter
    for i, a in enumerate(angles):
        begin = clock()
        gps.predict(a)
        times_ms[i] = (clock() - begin) * 1e3
    return {**latency_stats(times_ms), "fingers": len(gps.fingers)}


def bench_resgp(context: BenchContext) -> dict[str, Any]:
    """Res-GP per frame: HKVM (default solver, warm start) plus the four residual GPs."""
    from respilot.retarget.residual import ResGPRetargeter

    calibration = _operator_calibration(context)
    retargeter = ResGPRetargeter(context.hand, calibration)
    for frame in context.frames[:100]:
        retargeter.retarget(frame)
    retargeter.reset()
    times_ms = np.empty(len(context.frames))
    clock = time.perf_counter
    for i, frame in enumerate(context.frames):
        begin = clock()
        retargeter.retarget(frame)
        times_ms[i] = (clock() - begin) * 1e3
    # Each calibration pose, retargeted from a cold start, against its label on its active fingers.
    errors = []
    for sample in context.cache["samples"]:
        retargeter.reset()
        q = retargeter.retarget(sample.frame()).q
        errors += [
            float(np.abs(q[context.hand.fingers[f]] - sample.robot_q_rad[context.hand.fingers[f]]).max())
            for f in sample.active_fingers
        ]
    return {
        **latency_stats(times_ms),
        "calibration_pose_error_max_rad": max(errors),
        "calibration_pose_error_median_rad": float(np.median(errors)),
    }


def bench_gp_fit_operator(context: BenchContext) -> dict[str, Any]:
    """Fitting the four residual GPs of one operator: the fast fitter against the paper's (Adam, 3000 epochs)."""
    from respilot.calibration.fit import fit_finger

    calibration = _operator_calibration(context)
    fast, paper = {}, {}
    for finger, model in calibration.residual.items():
        fast[finger] = fit_finger(finger, model.inputs_rad, model.targets, fitter="lbfgs", constant_mean=False, seed=0)
        paper[finger] = fit_finger(finger, model.inputs_rad, model.targets, fitter="adam", constant_mean=False, seed=0)
    seconds = sum(m.fit_seconds for m in fast.values())
    return {
        **latency_stats([1e3 * m.fit_seconds for m in fast.values()]),
        "seconds": seconds,
        "log_marginal_likelihood": {f: m.log_marginal_likelihood for f, m in fast.items()},
        "paper_fitter_seconds": sum(m.fit_seconds for m in paper.values()),
        "paper_fitter_log_marginal_likelihood": {f: m.log_marginal_likelihood for f, m in paper.items()},
        "lml_margin_over_paper_min": min(fast[f].log_marginal_likelihood - paper[f].log_marginal_likelihood for f in fast),
        "poses_per_finger": {f: int(m.inputs_rad.shape[0]) for f, m in fast.items()},
    }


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
        from respilot.io.toggles import ConstraintToggles
        from respilot.pipeline.core import Pipeline
        from respilot.retarget.residual import ResGPRetargeter

        constrained = PIPELINE_CASES[name]
        fingers = tuple(f for f in context.hand.fingertips if f != "thumb")
        pipeline = Pipeline(
            ResGPRetargeter(context.hand, _operator_calibration(context)),
            ConstraintProjector(context.hand),
            ConstraintToggles(fingers, initial=constrained),
        )
        for frame in context.frames[:100]:
            pipeline.compute_desired_q(frame)
        pipeline.reset()
        n = len(context.frames)
        total = np.empty(n)
        stages = np.empty((n, len(STAGES)))
        residual = np.empty(n)
        excess = np.zeros(n)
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


BENCHMARKS: dict[str, Callable[[BenchContext], dict[str, Any]]] = {
    "hkvm": bench_hkvm,
    "hkvm_slsqp": bench_hkvm_slsqp,
    "gp_inference_4f": bench_gp_inference_4f,
    "resgp": bench_resgp,
    "gp_fit_operator": bench_gp_fit_operator,
    **{name: _pipeline_bench(name) for name in PIPELINE_CASES},
    "stage_hkvm": _stage_bench("pipeline_unconstrained", "base_ms"),
    "stage_residual_gp": _stage_bench("pipeline_unconstrained", "residual_ms"),
    "stage_toggles": _stage_bench("pipeline_unconstrained", "toggles_ms"),
    "stage_constraint_unconstrained": _stage_bench("pipeline_unconstrained", "constraint_ms"),
    "stage_constraint_index": _stage_bench("pipeline_index", "constraint_ms"),
    "stage_constraint_index_middle": _stage_bench("pipeline_index_middle", "constraint_ms"),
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


def plot_pipeline_timing(report: dict[str, Any], path: str | Path) -> Path | None:
    """The paper's timing figure: median time per stage for each pipeline case, as a stacked bar PNG.

    Returns the path, or None when the report has no pipeline results or matplotlib is missing.
    """
    cases = [name for name in PIPELINE_CASES if name in report["results"]]
    if not cases:
        return None
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        return None
    labels = {"base": "HKVM", "residual": "residual GPs", "constraint": "constraint projection", "toggles": "toggles"}
    figure = Figure(figsize=(7, 4), dpi=120)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot(1, 1, 1)
    bottom = np.zeros(len(cases))
    for stage in ("base", "residual", "constraint", "toggles"):
        values = np.array([report["results"][c]["stage_median_ms"][stage] for c in cases])
        axes.bar(range(len(cases)), values, bottom=bottom, label=labels[stage])
        bottom += values
    for i, case in enumerate(cases):
        result = report["results"][case]
        axes.text(
            i,
            bottom[i],
            f"median {result['median_ms']:.2f} ms\np99 {result['p99_ms']:.2f} ms",
            ha="center",
            va="bottom",
            fontsize=8,
        )
    axes.set_xticks(range(len(cases)), ["R_c = {}", "R_c = {index}", "R_c = {index, middle}"][: len(cases)])
    axes.set_ylabel("median time per frame [ms]")
    axes.set_ylim(0, max(bottom) * 1.35)
    axes.set_title("Res-GP pipeline per frame (Algorithm 2), by stage")
    axes.legend(loc="upper left", fontsize=8)
    figure.tight_layout()
    target = Path(path)
    write_atomic(target, lambda file: figure.savefig(file, format="png"))
    return target
