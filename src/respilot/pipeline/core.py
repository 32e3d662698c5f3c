"""Algorithm 2 of the paper (ComputeDesiredQ): one operator frame in, one safe q_c out.

    1. update R_c from the toggle events (pedals, keys) that arrived since the last frame (opt-in: and from
       the operator's pinches, :mod:`respilot.pipeline.intent`, which also cross-fades q_c when R_c changes)
    2. q_d = retargeter(frame)          (a base, or a base plus a residual: Res-GP is HKVM + residual GPs)
    3. q_c = constraint projection of q_d onto R_c                      (warm-started)
    4. with the projection's self-collision stage, the end of a detour faded (:mod:`respilot.pipeline.fade`)

Every result carries per-stage timings (the retargeter reports how much of its time was its residual, so
base and residual are timed apart without looking at its type) and the toggles it applied. Safety:
whatever a stage does, q_c is finite and inside the joint limits; if a stage raises (any exception: a
respilot error, a numpy or torch one) or returns something unusable, the last safe q_c is held and the
result says why, with the exception's type and the frame's time.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from respilot.constraints import ConstraintProjector
from respilot.frames import HandFrame
from respilot.io.toggles import ConstraintToggles, ToggleEvent
from respilot.optim.report import Status
from respilot.pipeline.fade import CommandFade
from respilot.retarget.base import Retargeter

if TYPE_CHECKING:
    from respilot.pipeline.intent import PinchIntent

__all__ = ["Pipeline", "PipelineResult", "StageTimings"]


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
        frame_timestamp_s: the frame's timestamp (source clock).
        constraint_residual_m: largest constraint violation after the projection (0 with R_c empty).
        q_d: (n,) the configuration before the constraint projection (the retargeter's output).
        intent: with a pinch-intent stage, why R_c is what it is (``index: intent 12 mm``); else empty.
        intent_states: with a pinch-intent stage, (finger, state) after this frame, the state ``free``, ``intent``,
            ``pedal`` or ``held_open`` (:meth:`respilot.pipeline.intent.PinchIntent.states`); else empty.
        intent_gaps_m: with a pinch-intent stage, (finger, the operator's thumb-to-fingertip distance [m]) in this
            frame (:meth:`respilot.pipeline.intent.PinchIntent.gaps_m`); else empty.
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
    intent: str = ""
    intent_states: tuple[tuple[str, str], ...] = ()
    intent_gaps_m: tuple[tuple[str, float], ...] = ()


_OK = (Status.CONVERGED, Status.ROUNDOFF)


class Pipeline:
    """ComputeDesiredQ: toggles, retargeter, constraints, safety.

    Args:
        retargeter: any retargeter (a base, or a base plus a residual).
        projector: the constraint projection (its hand must be the retargeter's).
        toggles: the R_c state; a new one with nothing constrained by default.
        intent: opt-in pinch intent (:mod:`respilot.pipeline.intent`): R_c from the operator's hand and the
            toggle events, and q_c cross-faded when R_c changes. None (the default): R_c from the toggles only.
    """

    def __init__(
        self,
        retargeter: Retargeter,
        projector: ConstraintProjector,
        toggles: ConstraintToggles | None = None,
        intent: PinchIntent | None = None,
    ) -> None:
        self.retargeter = retargeter
        self.hand = retargeter.hand
        self.projector = projector
        self.toggles = (
            toggles if toggles is not None else ConstraintToggles(tuple(f for f in self.hand.fingertips if f != "thumb"))
        )
        self._safe_q = self.hand.clip(np.zeros(self.hand.n_joints))
        self.intent = intent
        self._fade: CommandFade | None = intent.fade if intent is not None else None
        """The fade after the projection: the intent's (releases and detours), or with the self-collision stage and no
        intent one for the end of a detour alone."""
        if self._fade is None and projector.separation is not None:
            self._fade = CommandFade()

    @property
    def last_safe_q(self) -> NDArray[np.float64]:
        return self._safe_q.copy()

    def reset(self) -> None:
        """Back to the start: the retargeter's and projector's warm starts, R_c as it was at the start, q = rest."""
        self.retargeter.reset()
        self.projector.reset()
        self.toggles.reset()
        if self.intent is not None:
            self.intent.reset()
        if self._fade is not None:
            self._fade.reset()
        self._safe_q = self.hand.clip(np.zeros(self.hand.n_joints))

    def _robot_gap_m(self, finger: str) -> float:
        """The finger's fingertip distance from the thumb tip in the last command [m] (asked for when it engages)."""
        positions = self.hand.keypoint_positions(self._safe_q)
        return float(np.linalg.norm(positions[self.hand.fingertips[finger]] - positions[self.hand.fingertips["thumb"]]))

    def compute_desired_q(self, frame: HandFrame, toggle_events: Iterable[ToggleEvent] = ()) -> PipelineResult:
        """Run Algorithm 2 on one frame; never raises for what a stage does (the result says what went wrong)."""
        clock = time.perf_counter
        start = clock()
        status, message = Status.CONVERGED, ""
        applied: tuple[ToggleEvent, ...] = ()
        residual_m, base_ms, residual_ms = 0.0, 0.0, 0.0
        q_d, q_c = self._safe_q, self._safe_q
        after_toggles = after_retarget = start
        stage = "toggles"
        constrained, why = (self.toggles.active if self.intent is None else self.intent.active), ""
        try:
            applied = tuple(self.toggles.apply(toggle_events))
            if self.intent is not None:
                stage = "intent"
                constrained, why = self.intent.update(frame, applied)
            else:
                constrained = self.toggles.active
            after_toggles = after_retarget = clock()
            stage = "retargeter"
            result = self.retargeter.retarget(frame)
            after_retarget = clock()
            retarget_ms = (after_retarget - after_toggles) * 1e3
            residual_ms = min(max(result.residual_ms, 0.0), retarget_ms)
            base_ms = retarget_ms - residual_ms
            q_d = result.q
            if result.status not in _OK:
                status, message = result.status, f"retargeter: {result.message or result.status}"
            stage = "constraints"
            distances = None
            if self.intent is not None:
                distances = self.intent.hold_distances_m(
                    self.projector.config.distance_m, self.projector.grasp_distances_m, self._robot_gap_m, frame.timestamp_s
                )
            projected = self.projector.project(q_d, constrained, distances)
            residual_m = projected.residual_m
            if projected.status not in _OK and status in _OK:
                status, message = projected.status, f"constraints: {projected.message or projected.status}"
            q_c = projected.q
            if self._fade is not None:
                projector, pinching, previous = self.projector, constrained, self._safe_q
                clear = None if projector.separation is None else (lambda q: projector.keep_clear(q, pinching, previous))
                detour = projected.separated_pairs > 0
                q_c = self._fade.apply(q_d, q_c, self.hand.lower_rad, self.hand.upper_rad, clear, detour, frame.timestamp_s)
        except Exception as error:  # any stage, any exception: hold the last safe command and say why
            q_c, status = self._safe_q, Status.HELD
            message = f"{stage}: {type(error).__name__} at frame t={frame.timestamp_s:.3f} s: {error}"
        end = clock()
        if not (np.isfinite(q_c).all() and (q_c >= self.hand.lower_rad).all() and (q_c <= self.hand.upper_rad).all()):
            q_c, status, message = self._safe_q, Status.HELD, "a stage returned a non-finite or out-of-limit configuration"
        self._safe_q = q_c.copy()
        timings = StageTimings(
            toggles_ms=(after_toggles - start) * 1e3,
            base_ms=base_ms,
            residual_ms=residual_ms,
            constraint_ms=(end - after_retarget) * 1e3,
            total_ms=(end - start) * 1e3,
        )
        states = tuple(self.intent.states().items()) if self.intent is not None else ()
        gaps = tuple(self.intent.gaps_m().items()) if self.intent is not None else ()
        return PipelineResult(
            q_c.copy(), status, message, constrained, applied, timings, frame.timestamp_s, residual_m, q_d, why, states, gaps
        )
