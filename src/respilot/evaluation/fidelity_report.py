"""The fidelity evaluation's outputs: ``fidelity.md`` (the table), ``fidelity.json`` and ``fidelity.png``
(thumb-to-fingertip distance over the first sequence's pinches, the operator's against each method's).

Reads what :func:`respilot.evaluation.fidelity.evaluate_fidelity` returns; writes nothing else.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from respilot.evaluation.fidelity import Trace
from respilot.evaluation.fidelity_metrics import CONTACT_M, OVERCLOSED_M, PINCH_FINGERS, PINCH_M, episodes

LABELS = {"hkvm": "HKVM", "dexpilot": "DexPilot", "resgp": "Res-GP", "joint": "Joint", "ik": "IK", "gp": "GP"}
_BULKY = ("delays_ms", "pinch_gaps_mm", "collision_depths_mm", "second_difference_sq_sum", "second_difference_count")
_COLUMNS = (
    ("contact", "contact", "pct"),
    ("overclosed", "overclosed", "pct"),
    ("false engagement", "false_engagement", "pct"),
    ("engagement delay [ms]", "engagement_delay_ms", "ms"),
    ("median pinch gap [mm]", "median_pinch_gap_mm", "mm"),
    ("largest step [rad]", "largest_step_rad", "rad"),
    ("jerk RMS [rad/frame^2]", "jerk_rms", "jerk"),
    ("flips", "flips", "int"),
    ("self-collision frames", "self_collision", "collide"),
    ("median depth [mm]", "median_collision_depth_mm", "mm"),
)


def label(method: str) -> str:
    return LABELS.get(method, method)


def _cell(metrics: dict[str, Any], key: str, kind: str) -> str:
    value = metrics.get(key)
    if value is None:
        return "-"
    if kind == "pct":
        return f"{100 * value:.1f} %"
    if kind in ("ms", "mm"):
        return f"{value:.1f}"
    if kind == "rad":
        return f"{value:.3f}"
    if kind == "jerk":
        return f"{value:.4f}"
    if kind == "collide":
        share = metrics.get("self_collision_share")
        return f"{value} ({100 * share:.1f} %)" if share is not None else str(value)
    return str(value)


def markdown_table(evaluation: dict[str, Any]) -> str:
    """The pooled table (all sequences), one row per method, and a per-sequence contact table."""
    results = evaluation["results"]
    header = "| method | " + " | ".join(title for title, _, _ in _COLUMNS) + " |"
    lines = [header, "|" + "---|" * (len(_COLUMNS) + 1)]
    for method, metrics in results.items():
        lines.append(f"| {label(method)} | " + " | ".join(_cell(metrics, key, kind) for _, key, kind in _COLUMNS) + " |")
    first = next(iter(results.values()))
    names = ", ".join(entry["name"] for entry in evaluation["sequences"])
    lines += [
        "",
        f"Sequences: {names}; {first['frames']} frames, {first['pinch_frames']} pinch frames (thumb to index, middle or "
        f"ring tip < {1e3 * PINCH_M:.0f} mm) in {first['pinches']} pinches.{_input_note(evaluation['sequences'])}",
        "",
        "| method | " + " | ".join(f"contact ({finger})" for finger in PINCH_FINGERS) + " | most frequent colliding pair |",
        "|" + "---|" * (len(PINCH_FINGERS) + 2),
    ]
    for method, metrics in results.items():
        cells = [_cell(metrics["per_finger"][finger], "contact", "pct") for finger in PINCH_FINGERS]
        pairs = metrics["collision_pairs"]
        top = next(iter(pairs.items()), None)
        lines.append(f"| {label(method)} | " + " | ".join(cells) + f" | {f'{top[0]} ({top[1]})' if top else '-'} |")
    return "\n".join(lines)


def _input_note(sequences: list[dict[str, Any]]) -> str:
    """What the synthetic operators' frames were turned into (resampled, tracking noise), for the report."""
    note = ""
    rates = sorted({entry["frame_rate_hz"] for entry in sequences if entry.get("frame_rate_hz") is not None})
    if rates:
        note += f" The synthetic operators are sampled at {', '.join(f'{rate:g}' for rate in rates)} frames/s."
    noisy = sorted({entry.get("keypoint_noise_mm", 0.0) for entry in sequences} - {0.0})
    if noisy:
        levels = ", ".join(f"{level:g}" for level in noisy)
        note += (
            f" The methods read keypoints only, with {levels} mm of tracking noise per coordinate, as from a camera "
            "(glove angles, where a method needs them, derived from those); the operator's gaps above are the clean hand's."
        )
    return note


def _clean(value: Any) -> Any:
    if isinstance(value, dict):
        return {key: _clean(item) for key, item in value.items() if key not in _BULKY}
    if isinstance(value, list):
        return [_clean(item) for item in value]
    return value


def write_fidelity_report(evaluation: dict[str, Any], out: Path, *, wall_s: float | None = None) -> list[Path]:
    """``fidelity.md``, ``fidelity.json`` and ``fidelity.png`` in ``out`` (created); returns their paths."""
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(evaluation)
    md = out / "fidelity.md"
    timing = f"\n\nWall time: {wall_s:.0f} s.\n" if wall_s is not None else "\n"
    md.write_text(
        "# Fidelity: pinches and smoothness per method\n\n"
        "Each method's pipeline frame by frame (nothing toggled). contact: share of pinch frames with the robot's "
        f"fingertip spheres touching (tip centres <= {1e3 * CONTACT_M:.0f} mm); overclosed: centres < "
        f"{1e3 * OVERCLOSED_M:.0f} mm; false engagement: share of frames far from a pinch (> 40 mm) with that "
        "finger's constraint engaged; flips: frames with a joint step > 0.5 rad; self-collision: frames with "
        "proxies of different fingers (or a finger and the palm) interpenetrating by more than 1 mm, the distal "
        "links of the thumb and a pinching finger, and of two fingers pinching together, exempt.\n\n" + table + timing
    )
    payload = {key: value for key, value in evaluation.items() if key != "traces"}
    if wall_s is not None:
        payload["wall_s"] = wall_s
    js = out / "fidelity.json"
    js.write_text(json.dumps(_clean(payload), indent=2))
    png = out / "fidelity.png"
    plot_pinches(evaluation["traces"][0] if evaluation.get("traces") else {}, png, name=evaluation["sequences"][0]["name"])
    return [md, js, png]


def _window(trace: Trace, finger: int) -> tuple[int, int] | None:
    """Frames around the first pinch of this finger: 1 s before to 3 s after its start."""
    runs = episodes(trace.human_gap_m[:, finger] < PINCH_M)
    if not runs:
        return None
    rate = (len(trace.t_s) - 1) / max(trace.t_s[-1] - trace.t_s[0], 1e-9)
    start = max(runs[0][0] - int(rate), 0)
    return start, min(runs[0][0] + int(3 * rate), len(trace.t_s))


def plot_pinches(traces: dict[str, Trace], path: Path, *, name: str = "") -> None:
    """Thumb-to-fingertip distance over each finger's first pinch: the operator's and each method's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(len(PINCH_FINGERS), 1, figsize=(9, 8), squeeze=False)
    any_trace = next(iter(traces.values()), None)
    colours = plt.get_cmap("tab10")
    for row, finger in enumerate(PINCH_FINGERS):
        axis = axes[row, 0]
        window = _window(any_trace, row) if any_trace is not None else None
        if window is None:
            axis.text(0.5, 0.5, f"no {finger} pinch in this sequence", ha="center", va="center", transform=axis.transAxes)
            continue
        a, b = window
        assert any_trace is not None
        t = any_trace.t_s[a:b]
        pinch = any_trace.human_gap_m[a:b, row] < PINCH_M
        axis.fill_between(t, 0, 1, where=pinch, color="0.85", transform=axis.get_xaxis_transform(), label="human pinch")
        axis.plot(t, 1e3 * any_trace.human_gap_m[a:b, row], color="black", linewidth=2.2, label="operator")
        for k, (method, trace) in enumerate(traces.items()):
            axis.plot(t, 1e3 * trace.robot_gap_m[a:b, row], color=colours(k), linewidth=1.4, label=label(method))
        axis.axhline(1e3 * CONTACT_M, color="tab:green", linestyle="--", linewidth=0.9, label="robot tips touch (25 mm)")
        axis.axhline(1e3 * OVERCLOSED_M, color="tab:red", linestyle=":", linewidth=0.9, label="overclosed (10 mm)")
        axis.set_ylabel(f"thumb-{finger} [mm]")
        top = float(
            np.nanmax(
                [1e3 * any_trace.human_gap_m[a:b, row].max()] + [1e3 * tr.robot_gap_m[a:b, row].max() for tr in traces.values()]
            )
        )
        axis.set_ylim(0, min(max(top * 1.05, 40.0), 160.0))
        axis.grid(alpha=0.3)
    handles, labels = max((axis.get_legend_handles_labels() for axis in axes[:, 0]), key=lambda found: len(found[1]))
    if labels:
        figure.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8, frameon=False)
    axes[-1, 0].set_xlabel(f"time in {name or 'the sequence'} [s]")
    figure.suptitle(f"Fingertip distance through each finger's first pinch ({name}): operator vs robot")
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    figure.savefig(path, dpi=110)
    plt.close(figure)
