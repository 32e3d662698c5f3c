"""The fidelity metrics: how faithfully a method's q reproduces the operator's pinches, and how smooth it is.

Pure functions of arrays, after the pipeline: the human fingertip gaps (thumb tip to index, middle and
ring tips, from the frames' keypoints), the robot's (tip keypoint centres, from each q_c), which fingers'
constraints were engaged per frame (each result's R_c) and q itself. A pinch frame of a finger: human
gap below 15 mm; a frame far from a pinch: above 40 mm. The robot fingertips are 12 mm spheres centred
on the tip keypoints, so centres at most 25 mm apart touch (``contact``) and centres closer than 10 mm
are pressed into each other beyond the paper's 1 cm constraint distance (``overclosed``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError

PINCH_FINGERS: tuple[str, ...] = ("index", "middle", "ring")
"""The fingers the thumb pinches with (the robot's non-thumb fingers)."""
HUMAN_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}
"""MediaPipe indices of the human fingertips."""
PINCH_M = 0.015
APART_M = 0.040
CONTACT_M = 0.025
OVERCLOSED_M = 0.010
FLIP_RAD = 0.5


def human_gaps_m(keypoints_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 3) thumb tip to index, middle and ring tip distances of (T, 21, 3) human keypoints [m]."""
    keypoints = np.asarray(keypoints_m, dtype=np.float64)
    if keypoints.ndim != 3 or keypoints.shape[1:] != (21, 3):
        raise InvalidInputError(f"human keypoints must be (T, 21, 3), got {keypoints.shape}")
    tips = [HUMAN_TIPS[finger] for finger in PINCH_FINGERS]
    return np.linalg.norm(keypoints[:, tips] - keypoints[:, [HUMAN_TIPS["thumb"]]], axis=-1)


def robot_gaps_m(tips_m: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 3) thumb tip to index, middle and ring tip distances of (T, 4, 3) robot tip keypoints
    (thumb, index, middle, ring) [m]."""
    tips = np.asarray(tips_m, dtype=np.float64)
    if tips.ndim != 3 or tips.shape[1:] != (4, 3):
        raise InvalidInputError(f"robot tips must be (T, 4, 3) (thumb, index, middle, ring), got {tips.shape}")
    return np.linalg.norm(tips[:, 1:] - tips[:, :1], axis=-1)


def episodes(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the maximal runs of True in a (T,) mask (stop exclusive)."""
    padded = np.r_[False, np.asarray(mask, dtype=bool), False].astype(np.int8)
    edges = np.flatnonzero(np.diff(padded))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def pinch_metrics(
    t_s: NDArray[np.float64], human_gap_m: NDArray[np.float64], robot_gap_m: NDArray[np.float64], engaged: NDArray[np.bool_]
) -> dict[str, Any]:
    """Pinch fidelity of one sequence: (T,) times, (T, 3) human and robot gaps, (T, 3) constraint engaged.

    Counts are kept (``pinch_frames``, ``contact_frames``, ...) so that sequences can be pooled by
    :func:`pool`; shares are None when there is nothing to take a share of.
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    human, robot, engaged = np.asarray(human_gap_m), np.asarray(robot_gap_m), np.asarray(engaged, dtype=bool)
    shape = (t_s.shape[0], len(PINCH_FINGERS))
    for name, array in (("human gaps", human), ("robot gaps", robot), ("engaged", engaged)):
        if array.shape != shape:
            raise InvalidInputError(f"{name} must be {shape} (frames x {', '.join(PINCH_FINGERS)}), got {array.shape}")
    pinch, apart = human < PINCH_M, human > APART_M
    delays_ms: list[float] = []
    pinches = 0
    per_finger: dict[str, Any] = {}
    for k, finger in enumerate(PINCH_FINGERS):
        runs = episodes(pinch[:, k])
        pinches += len(runs)
        for start, stop in runs:
            hits = np.flatnonzero(engaged[start:stop, k])
            if hits.size:
                delays_ms.append(1e3 * float(t_s[start + hits[0]] - t_s[start]))
        frames, touching = int(pinch[:, k].sum()), int((pinch[:, k] & (robot[:, k] <= CONTACT_M)).sum())
        per_finger[finger] = {"pinch_frames": frames, "contact_frames": touching, "contact": _share(touching, frames)}
    counts = {
        "pinch_frames": int(pinch.sum()),
        "pinches": pinches,
        "contact_frames": int((pinch & (robot <= CONTACT_M)).sum()),
        "overclosed_frames": int((pinch & (robot < OVERCLOSED_M)).sum()),
        "apart_frames": int(apart.sum()),
        "engaged_apart_frames": int((apart & engaged).sum()),
        "engaged_pinches": len(delays_ms),
        "delays_ms": delays_ms,
        "pinch_gaps_mm": [float(x) for x in 1e3 * robot[pinch]],
    }
    return {**_pinch_shares(counts), "per_finger": per_finger, **counts}


def smoothness_metrics(q_rad: NDArray[np.float64]) -> dict[str, Any]:
    """Smoothness of a (T, n) trajectory, one row per input frame: the largest joint step [rad], the RMS
    of the second difference of q [rad per frame^2] and the frames with a joint step above 0.5 rad."""
    q = np.asarray(q_rad, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < 1:
        raise InvalidInputError(f"q must be (T, n) with T >= 1, got {q.shape}")
    steps = np.abs(np.diff(q, axis=0)).max(axis=1) if q.shape[0] > 1 else np.zeros(0)
    second = q[2:] - 2.0 * q[1:-1] + q[:-2]
    return {
        "largest_step_rad": float(steps.max()) if steps.size else 0.0,
        "jerk_rms": float(np.sqrt(np.mean(second**2))) if second.size else 0.0,
        "flips": int((steps > FLIP_RAD).sum()),
        "second_difference_sq_sum": float((second**2).sum()),
        "second_difference_count": int(second.size),
    }


def pool(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One method's metrics over several sequences: counts summed, shares and medians recomputed,
    smoothness worst-case (largest step), summed (flips, collisions) or pooled (jerk RMS)."""
    if not parts:
        raise InvalidInputError("nothing to pool: no sequences")
    keys = ("pinch_frames", "pinches", "contact_frames", "overclosed_frames", "apart_frames", "engaged_apart_frames")
    counts: dict[str, Any] = {key: sum(part[key] for part in parts) for key in keys}
    counts["engaged_pinches"] = sum(part["engaged_pinches"] for part in parts)
    counts["delays_ms"] = [d for part in parts for d in part["delays_ms"]]
    counts["pinch_gaps_mm"] = [g for part in parts for g in part["pinch_gaps_mm"]]
    per_finger = {}
    for finger in PINCH_FINGERS:
        frames = sum(part["per_finger"][finger]["pinch_frames"] for part in parts)
        touching = sum(part["per_finger"][finger]["contact_frames"] for part in parts)
        per_finger[finger] = {"pinch_frames": frames, "contact_frames": touching, "contact": _share(touching, frames)}
    square_sum = sum(part["second_difference_sq_sum"] for part in parts)
    square_count = sum(part["second_difference_count"] for part in parts)
    frames = sum(part["frames"] for part in parts)
    collisions = sum(part["self_collision"] for part in parts)
    depths_mm = [depth for part in parts for depth in part.get("collision_depths_mm", [])]
    return {
        **_pinch_shares(counts),
        "largest_step_rad": max(part["largest_step_rad"] for part in parts),
        "jerk_rms": float(np.sqrt(square_sum / square_count)) if square_count else 0.0,
        "flips": sum(part["flips"] for part in parts),
        "self_collision": collisions,
        "self_collision_share": _share(collisions, frames),
        "held_frames": sum(part.get("held_frames", 0) for part in parts),
        "median_collision_depth_mm": float(np.median(depths_mm)) if depths_mm else None,
        "collision_depths_mm": depths_mm,
        "frames": frames,
        "collision_pairs": _merge_tallies([part["collision_pairs"] for part in parts]),
        "per_finger": per_finger,
        "second_difference_sq_sum": square_sum,
        "second_difference_count": square_count,
        **counts,
    }


def _pinch_shares(counts: dict[str, Any]) -> dict[str, Any]:
    delays, gaps = counts["delays_ms"], counts["pinch_gaps_mm"]
    return {
        "contact": _share(counts["contact_frames"], counts["pinch_frames"]),
        "overclosed": _share(counts["overclosed_frames"], counts["pinch_frames"]),
        "false_engagement": _share(counts["engaged_apart_frames"], counts["apart_frames"]),
        "engagement_delay_ms": float(np.median(delays)) if delays else None,
        "median_pinch_gap_mm": float(np.median(gaps)) if gaps else None,
    }


def _share(part: int, whole: int) -> float | None:
    return part / whole if whole else None


def _merge_tallies(tallies: list[dict[str, int]]) -> dict[str, int]:
    merged: dict[str, int] = {}
    for tally in tallies:
        for key, count in tally.items():
            merged[key] = merged.get(key, 0) + count
    return dict(sorted(merged.items(), key=lambda item: -item[1]))
