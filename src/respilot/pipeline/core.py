"""Algorithm 2 of the paper (ComputeDesiredQ): one operator frame in, one safe q_c out.

    1. update R_c from the toggle events (pedals, keys) that arrived since the last frame
    2. q_o* = HKVM(frame)                                  (warm-started)
    3. q_d[f] = a(V(q_o*[f]) + xi_f*)  for every finger     (Res-GP; skipped for a plain base retargeter)
    4. q_c = constraint projection of q_d onto R_c          (warm-started)

Every result carries per-stage timings and the toggles it applied. Safety: whatever a stage does, q_c
is finite and inside the joint limits; if a stage raises or returns something unusable, the last safe
q_c is held and the result says why.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.constraints import ConstraintProjector
from respilot.errors import RespilotError
from respilot.frames import HandFrame
from respilot.io.toggles import ConstraintToggles, ToggleEvent
from respilot.optim.report import Status
from respilot.retarget.base import Retargeter, glove_angles_of
from respilot.retarget.residual import ResGPRetargeter


class StageTimings(NamedTuple):
    """Wall time of each stage of one frame [ms]."""

    toggles_ms: float
    base_ms: float
    residual_ms: float
    constraint_ms: float
    total_ms: float


class PipelineResult(NamedTuple):
    """One frame through Algorithm 2.

    Attributes:
        q_c: (n,) the safe desired configuration (finite, within limits).
        status: worst outcome of the stages (``converged`` when all went well).
        message: why, when not converged.
        constrained: R_c after this frame's toggles.
        toggles: the toggle events applied with this frame.
        timings: per-stage wall times.
        frame_timestamp_s: the frame's timestamp.
        constraint_residual_m: largest constraint violation after the projection (0 with R_c empty).
        q_d: (n,) the configuration before the constraint projection (HKVM + residual).
    """

    q_c: NDArray[np.float64]
    status: Status
    message: str
    constrained: frozenset[str]
    toggles: tuple[ToggleEvent, ...]
    timings: StageTimings
    frame_timestamp_s: float
    constraint_residual_m: float
    q_d: NDArray[np.float64]


_OK = (Status.CONVERGED, Status.ROUNDOFF)


class Pipeline:
    """ComputeDesiredQ: toggles, base retargeter, residual, constraints, safety.

    Args:
        retargeter: a :class:`ResGPRetargeter` (the method; HKVM and residual are timed separately) or
            any other retargeter (used as the base, no residual stage).
        projector: the constraint projection (its hand must be the retargeter's).
        toggles: the R_c state; a new one with nothing constrained by default.
    """

    def __init__(self, retargeter: Retargeter, projector: ConstraintProjector, toggles: ConstraintToggles | None = None) -> None:
        self.retargeter = retargeter
        self.hand = retargeter.hand
        self.projector = projector
        self.toggles = (
            toggles if toggles is not None else ConstraintToggles(tuple(f for f in self.hand.fingertips if f != "thumb"))
        )
        self._safe_q = self.hand.clip(np.zeros(self.hand.n_joints))

    @property
    def last_safe_q(self) -> NDArray[np.float64]:
        return self._safe_q.copy()

    def reset(self) -> None:
        self.retargeter.reset()
        self.projector.reset()
        self._safe_q = self.hand.clip(np.zeros(self.hand.n_joints))

    def compute_desired_q(self, frame: HandFrame, toggle_events: Iterable[ToggleEvent] = ()) -> PipelineResult:
        """Run Algorithm 2 on one frame."""
        clock = time.perf_counter
        start = clock()
        applied = tuple(self.toggles.apply(toggle_events))
        constrained = self.toggles.active
        after_toggles = clock()
        status, message = Status.CONVERGED, ""
        residual_m = 0.0
        q_d = self._safe_q
        base_end = residual_end = after_toggles
        try:
            if isinstance(self.retargeter, ResGPRetargeter):
                base = self.retargeter.hkvm.retarget(frame)
                base_end = clock()
                q_d = self.retargeter.residual_configuration(base.q, glove_angles_of(frame))
                q_d = self.hand.clip(q_d)
            else:
                base = self.retargeter.retarget(frame)
                base_end = clock()
                q_d = base.q
            residual_end = clock()
            if base.status not in _OK:
                status, message = base.status, f"base retargeter: {base.message or base.status}"
            projected = self.projector.project(q_d, constrained)
            residual_m = projected.residual_m
            if projected.status not in _OK and status in _OK:
                status, message = projected.status, f"constraints: {projected.message or projected.status}"
            q_c = projected.q
        except RespilotError as error:
            q_c, status, message = self._safe_q, Status.HELD, f"{type(error).__name__}: {error}"
            base_end = residual_end = max(base_end, residual_end)
        end = clock()
        if not (np.isfinite(q_c).all() and (q_c >= self.hand.lower_rad).all() and (q_c <= self.hand.upper_rad).all()):
            q_c, status, message = self._safe_q, Status.HELD, "a stage returned a non-finite or out-of-limit configuration"
        self._safe_q = q_c.copy()
        timings = StageTimings(
            toggles_ms=(after_toggles - start) * 1e3,
            base_ms=(base_end - after_toggles) * 1e3,
            residual_ms=(residual_end - base_end) * 1e3,
            constraint_ms=(end - residual_end) * 1e3,
            total_ms=(end - start) * 1e3,
        )
        return PipelineResult(q_c.copy(), status, message, constrained, applied, timings, frame.timestamp_s, residual_m, q_d)
