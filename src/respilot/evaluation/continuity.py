"""The continuity evaluation: flips, cost excess, recovery triggers and solve time of vector-matching presets
on the synthetic operators' sweeps (``respilot evaluate continuity``).

Data path: human frames (the workspace sweeps, 100 Hz) -> one HKVM/DexPilot preset's retargeter frame by frame
(warm started, as in the pipeline) -> q per frame, its eq.-1 cost and the CPU time of each ``retarget()``.
The cost excess of a frame is the eq.-1 cost of the output minus the lowest of the ``hkvm_plain`` preset's
cost on the same frame, a plain solve polished from the output and a fresh cold-start solve: how much
the continuity settings give up against the unregularised optimum, whichever basin that is in.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from respilot.config.load import load_config
from respilot.config.vector_matching import DexPilotConfig, HKVMConfig
from respilot.errors import InvalidInputError
from respilot.evaluation.fidelity import FidelitySequence
from respilot.evaluation.fidelity_metrics import FLIP_RAD
from respilot.factory import build_retargeter
from respilot.hands.robot import RobotHand
from respilot.retarget.vector_matching.retargeter import VectorMatchingRetargeter

__all__ = ["evaluate_continuity"]


def _retargeter(preset: str, hand: RobotHand) -> VectorMatchingRetargeter:
    config = load_config(preset)
    if not isinstance(config, (HKVMConfig, DexPilotConfig)):
        raise InvalidInputError(f"preset {preset!r} is not a vector-matching method's (hkvm or dexpilot)")
    retargeter = build_retargeter(config, hand)
    assert isinstance(retargeter, VectorMatchingRetargeter)
    return retargeter


def evaluate_continuity(
    sequences: Sequence[FidelitySequence],
    hand: RobotHand,
    presets: Sequence[str] = ("hkvm_plain", "hkvm"),
    *,
    excess: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per preset: ``flips``, ``largest_step_rad``, ``cpu_ms`` (median, p90, p99), the recovery's ``checks`` and
    ``triggers`` and, with ``excess``, the eq.-1 cost excess (median, p99; absolute and relative)."""
    say = progress or (lambda text: None)
    if not sequences:
        raise InvalidInputError("the continuity evaluation needs at least one sequence")
    reference = _retargeter("hkvm_plain", hand)
    results: dict[str, dict[str, Any]] = {}
    for preset in presets:
        flips, largest, checks, triggers = 0, 0.0, 0, 0
        times_ms: list[float] = []
        excess_abs: list[float] = []
        excess_rel: list[float] = []
        for sequence in sequences:
            retargeter = _retargeter(preset, hand)
            reference.reset()
            rows = []
            for frame in sequence.frames:
                start = time.thread_time_ns()
                result = retargeter.retarget(frame)
                times_ms.append((time.thread_time_ns() - start) * 1e-6)
                rows.append(result.q)
                if excess:
                    plain = reference.retarget(frame)
                    vectors = reference.vectors.human(reference.human_keypoints(frame))
                    polished = reference.solve(vectors, result.q)
                    fresh = reference._cold_solve(vectors, None, solvers=("newton",))
                    cost = reference.objective.vector_value(result.q)
                    best = min(plain.cost, float(polished.value), float(fresh.value))
                    excess_abs.append(cost - best)
                    excess_rel.append((cost - best) / best if best > 0 else 0.0)
            steps = np.abs(np.diff(np.stack(rows), axis=0)).max(axis=1)
            flips += int((steps > FLIP_RAD).sum())
            largest = max(largest, float(steps.max()) if steps.size else 0.0)
            if retargeter.recovery is not None:
                checks += retargeter.recovery.checks
                triggers += retargeter.recovery.fresh_triggers
            say(f"  {sequence.name} {preset}: {int((steps > FLIP_RAD).sum())} flips")
        times = np.array(times_ms)
        entry: dict[str, Any] = {
            "frames": int(times.size),
            "flips": flips,
            "largest_step_rad": largest,
            "cpu_ms": {q: float(np.percentile(times, p)) for q, p in (("median", 50), ("p90", 90), ("p99", 99))},
            "checks": checks,
            "triggers": triggers,
        }
        if excess:
            entry["excess"] = {
                "median": float(np.median(excess_abs)),
                "p99": float(np.percentile(excess_abs, 99)),
                "relative_median": float(np.median(excess_rel)),
                "relative_p99": float(np.percentile(excess_rel, 99)),
            }
        results[preset] = entry
    return results
