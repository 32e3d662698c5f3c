"""Benchmarks of the retargeters: HKVM (fast and paper solvers), the residual GPs, Res-GP on glove angles and on
keypoints alone, the paper's Res-GP, and the GP fit."""

from __future__ import annotations

import time
from typing import Any

import msgspec
import numpy as np

from respilot.bench.context import BenchContext, latency_stats, operator_calibration
from respilot.config import HKVMConfig, load_config
from respilot.frames import HandFrame
from respilot.optim import SlsqpSolver
from respilot.retarget.base import Retargeter
from respilot.retarget.hkvm import HKVMRetargeter

__all__ = ["PAPER_FRAMES", "RETARGETING_BENCHMARKS"]

PAPER_FRAMES = 100
"""Frames timed with the paper's settings: each takes its whole 100 ms budget, as in the paper."""


def _time_frames(retargeter: Retargeter, frames: tuple[HandFrame, ...] | list[HandFrame], warm_up: int = 100) -> dict[str, Any]:
    """Per-frame wall times [ms] and statuses over ``frames`` after warming caches on the first ``warm_up``."""
    for frame in frames[:warm_up]:
        retargeter.retarget(frame)
    retargeter.reset()
    times_ms = np.empty(len(frames))
    evals = np.empty(len(frames))
    statuses: dict[str, int] = {}
    clock = time.perf_counter
    for i, frame in enumerate(frames):
        begin = clock()
        result = retargeter.retarget(frame)
        times_ms[i] = (clock() - begin) * 1e3
        evals[i] = result.n_evals
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
    return {**latency_stats(times_ms), "evals_median": float(np.median(evals)), "statuses": statuses}


def _bench_hkvm(context: BenchContext, config: HKVMConfig, frames: tuple[HandFrame, ...], warm_up: int = 100) -> dict[str, Any]:
    retargeter = HKVMRetargeter(context.hand, config)
    for frame in frames[:warm_up]:  # warm caches and the interpreter, then start from scratch
        retargeter.retarget(frame)
    retargeter.reset()
    n = len(frames)
    times_ms, evals, costs = np.empty(n), np.empty(n, dtype=np.int64), np.empty(n)
    starts = np.empty((n, context.hand.n_joints))
    statuses: dict[str, int] = {}
    clock = time.perf_counter
    for i, frame in enumerate(frames):
        starts[i] = retargeter.previous_q
        begin = clock()
        result = retargeter.retarget(frame)
        times_ms[i] = (clock() - begin) * 1e3
        evals[i], costs[i] = result.n_evals, result.cost
        statuses[str(result.status)] = statuses.get(str(result.status), 0) + 1
    # Reference: the same problem from the same warm start, solved by SLSQP to a tight tolerance.
    tol = context.reference_tolerance
    reference = SlsqpSolver(context.hand.lower_rad, context.hand.upper_rad, ftol_rel=tol, xtol_rel=0.0, max_evals=5000)
    checker = HKVMRetargeter(context.hand, msgspec.structs.replace(config, time_budget_ms=None))
    excess = np.empty(n)
    for i, frame in enumerate(frames):
        vectors = checker.vectors.human(checker.human_keypoints(frame))
        excess[i] = costs[i] - checker.solve(vectors, starts[i], slsqp=reference).value
    return {
        **latency_stats(times_ms),
        "evals_median": float(np.median(evals)),
        "evals_p99": float(np.percentile(evals, 99)),
        "cost_median": float(np.median(costs)),
        "excess_cost_median": float(np.median(excess)),
        "excess_cost_max": float(np.max(excess)),
        "excess_cost_min": float(np.min(excess)),
        "reference": f"NLopt LD_SLSQP ftol_rel={tol:g} from the same warm start",
        "solver": config.solver,
        "statuses": statuses,
    }


def bench_hkvm(context: BenchContext) -> dict[str, Any]:
    """HKVM per frame, preset ``hkvm`` (projected Newton, exact Hessian, continuity and recovery)."""
    return _bench_hkvm(context, load_config("hkvm"), context.frames)


def bench_hkvm_plain(context: BenchContext) -> dict[str, Any]:
    """HKVM per frame, preset ``hkvm_plain`` (eq. 1 as written: no temporal term, no fresh solves)."""
    return {**_bench_hkvm(context, load_config("hkvm_plain"), context.frames), "preset": "hkvm_plain"}


def bench_hkvm_slsqp(context: BenchContext) -> dict[str, Any]:
    """HKVM per frame with NLopt SLSQP at the preset's tolerance (ftol_rel 1e-6)."""
    return _bench_hkvm(context, msgspec.structs.replace(load_config("hkvm"), solver="slsqp"), context.frames)


def bench_hkvm_paper(context: BenchContext) -> dict[str, Any]:
    """HKVM with the paper's settings as written (preset ``hkvm_paper``: SLSQP until its 100 ms budget), first frames."""
    frames = context.frames[:PAPER_FRAMES]
    return {**_bench_hkvm(context, load_config("hkvm_paper"), frames, warm_up=5), "preset": "hkvm_paper"}


def bench_gp_inference_4f(context: BenchContext) -> dict[str, Any]:
    """Posterior means of the four finger GPs (one fused evaluation) per frame."""
    gps = operator_calibration(context).residual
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


def _resgp(context: BenchContext, preset: str = "resgp") -> Retargeter:
    from respilot.factory import build_retargeter

    return build_retargeter("resgp", context.hand, calibration=operator_calibration(context, preset))


def _pose_errors(context: BenchContext, retargeter: Retargeter) -> dict[str, float]:
    """Each calibration pose retargeted from a cold start, against its label on its active fingers."""
    errors = []
    for sample in context.cache["samples"]:
        retargeter.reset()
        q = retargeter.retarget(sample.frame()).q
        fingers = context.hand.fingers
        errors += [float(np.abs(q[fingers[f]] - sample.robot_q_rad[fingers[f]]).max()) for f in sample.active_fingers]
    return {"calibration_pose_error_max_rad": max(errors), "calibration_pose_error_median_rad": float(np.median(errors))}


def bench_resgp(context: BenchContext) -> dict[str, Any]:
    """Res-GP per frame (preset ``resgp``: HKVM, anchored, plus the four residual GPs) on glove angles and keypoints."""
    retargeter = _resgp(context)
    return {**_time_frames(retargeter, context.frames), **_pose_errors(context, retargeter)}


def bench_resgp_keypoints(context: BenchContext) -> dict[str, Any]:
    """Res-GP per frame from keypoints alone (a camera tracker): the glove angles come from the inverse hand model."""
    frames = [HandFrame(f.timestamp_s, keypoints_palm_m=f.keypoints_palm_m) for f in context.frames]
    return _time_frames(_resgp(context), frames)


def bench_resgp_paper(context: BenchContext) -> dict[str, Any]:
    """Res-GP with the paper's settings as written (preset ``resgp_paper``), first frames."""
    calibration = operator_calibration(context, "resgp_paper")
    retargeter = _resgp(context, "resgp_paper")
    timing = _time_frames(retargeter, context.frames[:PAPER_FRAMES], warm_up=5)
    fit_s = sum(m.fit_seconds for m in calibration.residual.models.values())
    return {**timing, **_pose_errors(context, retargeter), "gp_fit_seconds": fit_s, "preset": "resgp_paper"}


def bench_gp_fit_operator(context: BenchContext) -> dict[str, Any]:
    """Fitting the four residual GPs of one operator: the ``resgp`` fitter against the paper's (``resgp_paper``)."""
    from respilot.residual.gp import fit_finger_gp

    calibration = operator_calibration(context)
    fast_options = load_config("resgp").gp
    paper_options = load_config("resgp_paper").gp
    fast, paper = {}, {}
    for finger, model in calibration.residual.models.items():
        fast[finger] = fit_finger_gp(finger, model.inputs_rad, model.targets, fast_options, constant_mean=False)
        paper[finger] = fit_finger_gp(finger, model.inputs_rad, model.targets, paper_options, constant_mean=False)
    return {
        **latency_stats([1e3 * m.fit_seconds for m in fast.values()]),
        "seconds": sum(m.fit_seconds for m in fast.values()),
        "log_marginal_likelihood": {f: m.log_marginal_likelihood for f, m in fast.items()},
        "paper_fitter_seconds": sum(m.fit_seconds for m in paper.values()),
        "paper_fitter_log_marginal_likelihood": {f: m.log_marginal_likelihood for f, m in paper.items()},
        "lml_margin_over_paper_min": min(fast[f].log_marginal_likelihood - paper[f].log_marginal_likelihood for f in fast),
        "poses_per_finger": {f: int(m.inputs_rad.shape[0]) for f, m in fast.items()},
    }


RETARGETING_BENCHMARKS = {
    "hkvm": bench_hkvm,
    "hkvm_plain": bench_hkvm_plain,
    "hkvm_slsqp": bench_hkvm_slsqp,
    "hkvm_paper": bench_hkvm_paper,
    "gp_inference_4f": bench_gp_inference_4f,
    "resgp": bench_resgp,
    "resgp_keypoints": bench_resgp_keypoints,
    "resgp_paper": bench_resgp_paper,
    "gp_fit_operator": bench_gp_fit_operator,
}
