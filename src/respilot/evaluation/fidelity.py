"""The fidelity evaluation: each method's pipeline on each operator sequence, frame by frame, scored on
pinches, smoothness and self-collision (``respilot evaluate fidelity``).

Data path: human frames (100 Hz; glove angles and keypoints) -> the method's pipeline (Algorithm 2,
nothing toggled: the baselines and Res-GP as they are; a method with its own pinch-intent stage shows
up through each result's R_c) -> q_c per frame -> the robot's tip keypoints and collision proxies ->
:mod:`~respilot.evaluation.fidelity_metrics` and :mod:`~respilot.hands.collision`.
Sequences are the synthetic operators' workspace sweeps (which pinch each finger near and far from the
palm) and, optionally, real recordings; :func:`with_frame_rate` resamples a sweep (a camera's 30 frames/s, a glove's
120), :func:`with_tracking_noise` turns it into what a camera would report (noisy keypoints only), the metrics still
reading the clean hand.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.model import Calibration
from respilot.config.pipeline_methods import SELF_COLLISION_MARGIN_M
from respilot.errors import InvalidInputError, MissingInputError
from respilot.evaluation.fidelity_metrics import (
    APART_M,
    PINCH_FINGERS,
    PINCH_M,
    human_gaps_m,
    pinch_metrics,
    pool,
    robot_gaps_m,
    smoothness_metrics,
)
from respilot.evaluation.operators import OperatorProfile
from respilot.factory import CALIBRATED, build_pipeline, constraint_for, intent_for, retargeting_method
from respilot.frames import HandFrame
from respilot.hands.collision import SelfCollisionModel
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.pipeline.core import Pipeline
from respilot.retarget.base import glove_angles_of

DEFAULT_METHODS: tuple[str, ...] = ("hkvm", "dexpilot", "resgp", "resgp_intent")
SAFE_SUFFIX = "_safe"
"""A method name with this suffix (``resgp_safe``) is that method with the projection's self-collision stage on."""
SAFE_MARGIN_M = SELF_COLLISION_MARGIN_M
"""The clearance of the ``_safe`` variants [m] (the suggested value of ``ConstraintConfig.self_collision_margin_m``)."""
MIN_FRAMES = 10


@dataclass
class FidelitySequence:
    """One operator's frames (with glove angles and keypoints) and their calibration, if any."""

    name: str
    frames: list[HandFrame]
    calibration: Calibration | None = None
    skipped_frames: int = 0
    truth_keypoints_m: NDArray[np.float64] | None = None
    """(T, 21, 3) the operator's keypoints [m, palm frame] before tracking noise, which the pinch metrics then read;
    None: the frames' own."""
    keypoint_noise_m: float = 0.0
    """The tracking noise added to the frames' keypoints (:func:`with_tracking_noise`) [m, per coordinate]."""
    frame_rate_hz: float | None = None
    """The rate the frames were resampled to (:func:`with_frame_rate`) [Hz]; None: as generated or recorded."""


@dataclass
class Trace:
    """One method on one sequence, frame by frame: what the figure and the metrics read."""

    t_s: NDArray[np.float64]
    human_gap_m: NDArray[np.float64]
    robot_gap_m: NDArray[np.float64]
    engaged: NDArray[np.bool_]
    q_rad: NDArray[np.float64]
    collisions: list[list[tuple[str, str]]] = field(default_factory=list)
    held_frames: int = 0
    collision_depths_m: list[float] = field(default_factory=list)
    """The deepest interpenetration of each colliding frame [m]."""
    projection_ms: list[float] = field(default_factory=list)
    """Each frame's constraint-projection time (StageTimings.constraint_ms) [ms]."""
    separated: list[bool] = field(default_factory=list)
    """Each frame: whether the projection's self-collision stage solved (False when it is off)."""


def operator_sequence(profile: OperatorProfile, hand: RobotHand, *, passes: int = 3, calibrate: bool = True) -> FidelitySequence:
    """A synthetic operator's workspace sweep as frames, with their calibration (``calibrate``: for the learned methods)."""
    from respilot.evaluation.sweep import workspace_sweep
    from respilot.evaluation.workspace_eval import calibrate_profile

    calibration = calibrate_profile(profile, hand) if calibrate else None
    t_s, angles = workspace_sweep(profile, passes=passes)
    keypoints = profile.operator.hand.keypoints(angles)
    frames = [HandFrame(float(t), a, k) for t, a, k in zip(t_s, angles, keypoints, strict=True)]
    return FidelitySequence(profile.name, frames, calibration)


MIN_RATE_HZ, MAX_RATE_HZ = 10.0, 1000.0


def with_frame_rate(sequence: FidelitySequence, rate_hz: float) -> FidelitySequence:
    """``sequence`` sampled at ``rate_hz`` [Hz] over the same span: each frame's glove angles and keypoints
    interpolated linearly in time between the two frames around it (the sweeps are generated at 100 Hz; a 10 ms
    interval moves a fingertip well under a millimetre at the sweeps' speeds), frame i at ``t_0 + i / rate_hz``.

    Resample before adding tracking noise (:func:`with_tracking_noise`): the truth the metrics read is the frames'.

    Raises:
        InvalidInputError: a rate outside 10-1000 Hz, frames without glove angles or keypoints, timestamps that do
            not increase, or a sequence with tracking noise already.
    """
    if not (np.isfinite(rate_hz) and MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ):
        raise InvalidInputError(f"the frame rate must be {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz, got {rate_hz}")
    t = np.array([frame.timestamp_s for frame in sequence.frames], dtype=np.float64)
    if len(t) < 2 or not (np.diff(t) > 0).all():
        raise InvalidInputError(f"{sequence.name}: resampling needs at least 2 frames with increasing timestamps")
    if sequence.truth_keypoints_m is not None:
        raise InvalidInputError(f"{sequence.name}: resample before adding tracking noise")
    if any(frame.glove_angles_rad is None for frame in sequence.frames):
        raise InvalidInputError(f"{sequence.name}: resampling needs glove angles in every frame")
    angles = np.stack([np.asarray(frame.glove_angles_rad, dtype=np.float64) for frame in sequence.frames])
    keypoints = np.stack([_keypoints(frame) for frame in sequence.frames])
    new_t = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    after = np.clip(np.searchsorted(t, new_t, side="right"), 1, len(t) - 1)
    w = np.clip((new_t - t[after - 1]) / (t[after] - t[after - 1]), 0.0, 1.0)
    new_angles = (1.0 - w)[:, None] * angles[after - 1] + w[:, None] * angles[after]
    new_points = (1.0 - w)[:, None, None] * keypoints[after - 1] + w[:, None, None] * keypoints[after]
    frames = [HandFrame(float(s), a, k) for s, a, k in zip(new_t, new_angles, new_points, strict=True)]
    return dataclasses.replace(sequence, frames=frames, truth_keypoints_m=None, frame_rate_hz=float(rate_hz))


def with_tracking_noise(sequence: FidelitySequence, noise_m: float, *, seed: int = 0) -> FidelitySequence:
    """``sequence`` as a camera would report it: keypoints only (no glove angles: a method that reads them derives
    them from the keypoints by the inverse human model, as in a live camera run), each coordinate of each keypoint
    with independent Gaussian noise of standard deviation ``noise_m`` [m], expressed again in the palm frame (whose
    estimate from the wrist and knuckles the noise moves too). The clean keypoints stay the metrics' truth
    (``truth_keypoints_m``).

    Raises:
        InvalidInputError: a negative or non-finite ``noise_m``.
    """
    if not np.isfinite(noise_m) or noise_m < 0.0:
        raise InvalidInputError(f"the tracking noise must be a finite length >= 0 m, got {noise_m}")
    clean = np.stack([_keypoints(frame) for frame in sequence.frames])
    noisy = clean + np.random.default_rng(seed).normal(0.0, noise_m, clean.shape)
    frames = [HandFrame.from_keypoints(points, frame.timestamp_s) for points, frame in zip(noisy, sequence.frames, strict=True)]
    return dataclasses.replace(sequence, frames=frames, truth_keypoints_m=clean, keypoint_noise_m=float(noise_m))


def recording_sequence(
    path: str | Path, hand: RobotHand, *, calibration: str | Path | None = None, side: str = "right", name: str | None = None
) -> FidelitySequence:
    """A recording (``respilot retarget``'s input format) completed in batch to both halves, with its operator's
    calibration if given (needed by the learned methods). Unusable frames are left out and counted.

    Raises:
        InvalidInputError, CalibrationError: an unreadable recording or calibration, too few usable frames.
    """
    from respilot.calibration.file import load_calibration
    from respilot.config.load import load_config
    from respilot.factory import human_hand_of
    from respilot.io.recording import check_side, load_recording

    loaded = None if calibration is None else load_calibration(calibration, hand=hand)
    human = human_hand_of(loaded.settings if loaded is not None else load_config("hkvm"))
    source = load_recording(path)
    check_side(source, side, path)
    recording = source.completed(human, side=side)
    frames, skipped = [], 0
    for i in range(len(recording)):
        try:
            frame = recording.frame(i, side=side)
        except InvalidInputError:
            skipped += 1
            continue
        if frame.keypoints_palm_m is None or frame.glove_angles_rad is None:
            skipped += 1
            continue
        frames.append(frame)
    if len(frames) < MIN_FRAMES:
        raise InvalidInputError(f"{path}: only {len(frames)} usable frames of {len(recording)} (need at least {MIN_FRAMES})")
    label = name or (str(loaded.operator.get("name")) if loaded is not None and loaded.operator.get("name") else Path(path).stem)
    return FidelitySequence(label, frames, loaded, skipped)


def run_pipeline(
    pipeline: Pipeline,
    frames: Sequence[HandFrame],
    collision: SelfCollisionModel | None = None,
    truth_keypoints_m: NDArray[np.float64] | None = None,
) -> Trace:
    """Every frame through ``pipeline`` in order (fresh warm starts); the gaps, R_c and collisions per frame. The
    operator's gaps come from ``truth_keypoints_m`` when given (frames with tracking noise), else from the frames."""
    hand = pipeline.hand
    tips = [hand.fingertips[finger] for finger in ("thumb", *PINCH_FINGERS)]
    pipeline.reset()
    keypoints = np.stack([_keypoints(frame) for frame in frames]) if truth_keypoints_m is None else truth_keypoints_m
    if len(keypoints) != len(frames):
        raise InvalidInputError(f"{len(keypoints)} truth keypoint rows for {len(frames)} frames")
    human = human_gaps_m(keypoints)
    q_rows, engaged_rows, tip_rows, collisions = [], [], [], []
    held, depths_m, projection_ms, separated = 0, [], [], []
    separation = pipeline.projector.separation
    for k, frame in enumerate(frames):
        result = pipeline.compute_desired_q(frame)
        held += result.status == Status.HELD
        projection_ms.append(result.timings.constraint_ms)
        separated.append(separation is not None and separation.last_solved)
        q_rows.append(result.q_c)
        engaged_rows.append([finger in result.constrained for finger in PINCH_FINGERS])
        tip_rows.append(hand.keypoint_positions(result.q_c)[tips])
        if collision is not None:
            pinching = {f for j, f in enumerate(PINCH_FINGERS) if human[k, j] < PINCH_M} | set(result.constrained)
            contacts = collision.contacts(result.q_c, pinching)
            collisions.append([(c.first, c.second) for c in contacts])
            if contacts:
                depths_m.append(max(c.depth_m for c in contacts))
    t_s = np.array([frame.timestamp_s for frame in frames])
    return Trace(
        t_s,
        human,
        robot_gaps_m(np.stack(tip_rows)),
        np.array(engaged_rows, dtype=bool),
        np.stack(q_rows),
        collisions,
        held,
        depths_m,
        projection_ms,
        separated,
    )


def trace_metrics(trace: Trace) -> dict[str, Any]:
    """All metrics of one method on one sequence (counts kept for pooling)."""
    metrics = pinch_metrics(trace.t_s, trace.human_gap_m, trace.robot_gap_m, trace.engaged)
    metrics.update(smoothness_metrics(trace.q_rad))
    tally: dict[str, int] = {}
    for contacts in trace.collisions:
        for first, second in contacts:
            key = f"{first} / {second}"
            tally[key] = tally.get(key, 0) + 1
    frames = len(trace.t_s)
    colliding = sum(1 for contacts in trace.collisions if contacts)
    metrics.update(
        frames=frames,
        self_collision=colliding,
        self_collision_share=colliding / frames if frames else None,
        collision_pairs=tally,
        held_frames=trace.held_frames,
        collision_depths_mm=[1e3 * depth for depth in trace.collision_depths_m],
        median_collision_depth_mm=1e3 * float(np.median(trace.collision_depths_m)) if trace.collision_depths_m else None,
        rate_hz=float((frames - 1) / (trace.t_s[-1] - trace.t_s[0])) if frames > 1 and trace.t_s[-1] > trace.t_s[0] else None,
    )
    return metrics


def evaluate_fidelity(
    sequences: Sequence[FidelitySequence],
    hand: RobotHand,
    *,
    methods: tuple[str, ...] = DEFAULT_METHODS,
    progress: Callable[[str], None] | None = None,
    keep_traces: int = 1,
) -> dict[str, Any]:
    """Every method on every sequence: ``{"results": {method: pooled metrics}, "sequences": [...], ...}``.

    The traces of the first ``keep_traces`` sequences are returned under ``"traces"`` (for the figure).

    Raises:
        MissingInputError: a learned method on a sequence without a calibration.
    """
    from respilot.evaluation.workspace_eval import build_method

    say = progress or (lambda text: None)
    if not sequences:
        raise InvalidInputError("the fidelity evaluation needs at least one sequence")
    collision = SelfCollisionModel(hand)
    per_sequence: list[dict[str, Any]] = []
    traces: list[dict[str, Trace]] = []
    stage: dict[str, tuple[list[float], list[bool]]] = {method: ([], []) for method in methods}
    for index, sequence in enumerate(sequences):
        angles = np.stack([glove_angles_of(frame) for frame in sequence.frames])  # Joint's range
        results: dict[str, Any] = {}
        kept: dict[str, Trace] = {}
        for method in methods:
            if (
                retargeting_method(method.removesuffix(SAFE_SUFFIX)) in CALIBRATED
                and method != "joint"
                and sequence.calibration is None
            ):
                raise MissingInputError(f"method {method!r} needs a calibration for sequence {sequence.name!r} (--calibration)")
            start = time.perf_counter()
            base = method.removesuffix(SAFE_SUFFIX)
            intent = intent_for(base, sequence.calibration)  # resgp_intent: Res-GP plus the pinch-intent stage
            retargeter = build_method(retargeting_method(base), hand, sequence.calibration, angles)  # type: ignore[arg-type]
            constraint = constraint_for(base)  # resgp_intent: with the self-collision stage
            if base != method:
                constraint = dataclasses.replace(constraint, self_collision_margin_m=SAFE_MARGIN_M)
            pipeline = build_pipeline(retargeter, constraint=constraint, intent=intent)
            trace = run_pipeline(pipeline, sequence.frames, collision, sequence.truth_keypoints_m)
            stage[method][0].extend(trace.projection_ms)
            stage[method][1].extend(trace.separated)
            metrics = trace_metrics(trace)
            metrics["seconds"] = time.perf_counter() - start
            results[method] = metrics
            if index < keep_traces:
                kept[method] = trace
            say(f"  {sequence.name} {method:<9} {summary_line(metrics)}")
        per_sequence.append(
            {
                "name": sequence.name,
                "frames": len(sequence.frames),
                "skipped_frames": sequence.skipped_frames,
                "keypoint_noise_mm": 1e3 * sequence.keypoint_noise_m,
                "frame_rate_hz": sequence.frame_rate_hz,
                "results": results,
            }
        )
        if kept:
            traces.append(kept)
    pooled = {method: pool([entry["results"][method] for entry in per_sequence]) for method in methods}
    for method in methods:
        pooled[method]["projection"] = projection_summary(*stage[method])
    thresholds = {"pinch_m": PINCH_M, "apart_m": APART_M}
    return {"results": pooled, "sequences": per_sequence, "thresholds": thresholds, "traces": traces}


def projection_summary(times_ms: Sequence[float], separated: Sequence[bool]) -> dict[str, Any]:
    """The projection stage's latency per frame (median, p99) over all frames and over the frames in which
    the self-collision stage solved, and how many those were."""
    times, active = np.asarray(times_ms, dtype=np.float64), np.asarray(separated, dtype=bool)

    def stats(values: NDArray[np.float64]) -> dict[str, float | None]:
        if not values.size:
            return {"median_ms": None, "p99_ms": None}
        return {"median_ms": float(np.median(values)), "p99_ms": float(np.percentile(values, 99))}

    return {
        "frames": int(times.size),
        "separation_frames": int(active.sum()),
        "separation_share": float(active.mean()) if active.size else None,
        "all": stats(times),
        "separating": stats(times[active]),
        "clear": stats(times[~active]),
    }


def summary_line(metrics: dict[str, Any]) -> str:
    """``contact 24% overclosed 0% ...`` for progress lines."""

    def percent(value: float | None) -> str:
        return "-" if value is None else f"{100 * value:.0f}%"

    return (
        f"contact {percent(metrics['contact'])} overclosed {percent(metrics['overclosed'])} "
        f"false {percent(metrics['false_engagement'])} flips {metrics['flips']} jerk {metrics['jerk_rms']:.4f} "
        f"collisions {metrics['self_collision']}"
    )


def _keypoints(frame: HandFrame) -> NDArray[np.float64]:
    if frame.keypoints_palm_m is None:
        raise InvalidInputError(f"frame t={frame.timestamp_s:.3f} s has no keypoints (the pinch metrics need them)")
    return frame.keypoints_palm_m
