"""The live view's panel texts (Markdown): R_c, the pinch intent, the stage timings, calibration, the status.

Where it sits: called by the view's own thread (:mod:`respilot.view.live`) with the newest values; pure
functions of them, so what the page says can be checked without a browser.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from respilot.frames import HandFrame
from respilot.pipeline.controller import Command
from respilot.pipeline.core import PipelineResult
from respilot.view.hand_geometry import HandGeometry

if TYPE_CHECKING:
    from respilot.view.live import CalibrationPose

__all__ = ["INTENT_LABELS", "calibration_text", "constraints_text", "intent_text", "status_text", "timings_text"]

INTENT_LABELS = {
    "free": "free",
    "intent": "**engaged by intent** (orange)",
    "pedal": "**engaged by the pedal** (orange)",
    "held_open": "**held open by the pedal** (teal tip)",
}
"""How the intent panel names each pinch-intent state."""

_BY = {"intent": " by intent", "pedal": " by the pedal"}


def constraints_text(geometry: HandGeometry, constrained: frozenset[str], intent_states: Sequence[tuple[str, str]] = ()) -> str:
    """R_c, one line per finger (with pinch intent: what engaged each constrained finger, and which are held open)."""
    states = dict(intent_states)
    fingers = [f for f in geometry.hand.fingertips if f != "thumb"]
    rows = []
    for f in fingers:
        if f in constrained:
            rows.append(f"- **{f}** to the thumb (orange){_BY.get(states.get(f, ''), '')}")
        else:
            rows.append(f"- {f}: free" + (" (held open)" if states.get(f) == "held_open" else ""))
    return "\n".join(rows) if constrained else "none: every finger free\n\n" + "\n".join(rows)


def intent_text(intent_states: Sequence[tuple[str, str]], reason: str, gaps_m: Sequence[tuple[str, float]] = ()) -> str:
    """The pinch intent panel: each finger's state, with its thumb-tip gap when it is not free, then the reason."""
    if not intent_states:
        return "no pinch-intent stage (method without intent)"
    gaps = dict(gaps_m)
    rows = [
        f"- {finger}: {INTENT_LABELS.get(state, state)}"
        + (f", {1e3 * gaps[finger]:.0f} mm" if finger in gaps and state != "free" else "")
        for finger, state in intent_states
    ]
    why = f"reason: `{reason}`" if reason else "reason: every finger free"
    return "\n".join(rows) + "\n\n" + why


def timings_text(result: PipelineResult) -> str:
    t = result.timings
    return (
        "| toggles | base | residual | constraint | total |\n|---|---|---|---|---|\n"
        f"| {t.toggles_ms:.3f} | {t.base_ms:.3f} | {t.residual_ms:.3f} | {t.constraint_ms:.3f} | {t.total_ms:.3f} |"
    )


def calibration_text(pose: CalibrationPose) -> str:
    state = f"\n\n_{pose.state_text}_" if pose.state_text else ""
    return f"**pose {pose.index + 1} of {pose.total}: {pose.pose_id}**\n\n{pose.instruction}{state}"


def status_text(
    frame: HandFrame | None,
    result: PipelineResult | None,
    command: Command | None,
    frames_seen: int,
    ended: bool,
    calibrating: bool,
    source: str,
) -> str:
    lines = ["**calibration**" if calibrating else ("**run ended**" if ended else "**live**")]
    if frame is None:
        lines.append("waiting for the first frame")
    else:
        keypoints = "" if frame.keypoints_palm_m is not None else " (glove angles only: drawn on a model hand)"
        lines.append(f"frames: {frames_seen}, newest t = {frame.timestamp_s:.3f} s{keypoints}")
    if command is not None:
        lines.append(
            f"command t = {command.time_s:.3f} s: `{command.status}`" + (f": {command.message}" if command.message else "")
        )
    if result is not None:
        lines.append(f"pipeline: `{result.status}`" + (f": {result.message}" if result.message else ""))
    lines.append(f"robot shapes: {source}")
    return "\n\n".join(lines)
