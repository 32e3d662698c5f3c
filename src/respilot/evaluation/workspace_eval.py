"""The workspace comparison of the paper (Tables 1 and 2): every retargeter on every operator's sweep.

Per operator: calibrate on the 24 poses (their own matching), fit the GP-based methods, train the
neural ones, generate the operator's workspace sweep (separate data), retarget it with each of the
eight methods and measure the joint and fingertip workspaces (Algorithm 1). The Joint baseline takes
its human ranges from the sweep itself, as the paper's does from the operator's recording.
:func:`evaluate_recording` runs the same comparison on a real operator: their workspace recording and
their calibration file (``respilot evaluate workspace --recording R.npz --calibration C.json``).
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.fit import calibrate
from respilot.calibration.model import Calibration
from respilot.calibration.poses import load_pose_library
from respilot.config.learned import ResGPConfig
from respilot.config.load import METHODS as _METHODS
from respilot.config.load import load_config
from respilot.errors import InvalidInputError
from respilot.evaluation.operators import OperatorProfile
from respilot.evaluation.sweep import workspace_sweep
from respilot.evaluation.workspace import fingertip_workspace, joint_workspace
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, require_glove_angles

MIN_RECORDING_FRAMES = 100
METHODS: tuple[str, ...] = tuple(_METHODS)
LABELS = {
    "joint": "Joint",
    "ik": "IK",
    "hkvm": "HKVM",
    "dexpilot": "DexPilot",
    "nn": "NN",
    "gp": "GP",
    "resnn": "Res-NN",
    "resgp": "Res-GP (ours)",
}


def build_method(
    method: str, hand: RobotHand, calibration: Calibration, sweep_angles: NDArray[np.float64], *, nn_epochs: int | None = None
) -> Retargeter:
    """One of the eight retargeters for this operator, by the factory (Joint's range: the sweep's angles)."""
    from respilot.factory import build_retargeter, with_epochs

    settings: Any = method
    if method in ("nn", "resnn") and nn_epochs is not None:
        settings = with_epochs(load_config(method), nn_epochs)
    return build_retargeter(
        settings, hand, calibration=calibration, recorded_angles_rad=sweep_angles if method == "joint" else None
    )


def calibrate_profile(profile: OperatorProfile, hand: RobotHand) -> Calibration:
    """The synthetic operator's calibration with the shipped Res-GP settings (as ``respilot calibrate``)."""
    library = load_pose_library(hand=hand)
    settings = load_config("resgp", expect=ResGPConfig)
    return calibrate(profile.operator.calibrate(library), hand, library, operator={"name": profile.name}, settings=settings)


def evaluate_operator(
    profile: OperatorProfile,
    hand: RobotHand,
    *,
    methods: tuple[str, ...] = METHODS,
    nn_epochs: int | None = None,
    progress: Callable[[str], None] | None = None,
    keep: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Workspaces of every method on one synthetic operator: {method: {"joint_rad4", "fingertip_cm3", ...}}.

    ``keep``, if given, receives the calibration, the sweep and the built retargeters (for the
    qualitative figure, so that nothing is trained twice).
    """
    say = progress or (lambda text: None)
    say(f"{profile.name}: calibrating on the calibration poses")
    calibration = calibrate_profile(profile, hand)
    t_s, angles = workspace_sweep(profile)
    keypoints = profile.operator.hand.keypoints(angles)
    frames = [HandFrame(float(t), a, k) for t, a, k in zip(t_s, angles, keypoints, strict=True)]
    evaluation = evaluate_frames(
        profile.name, hand, calibration, frames, methods=methods, nn_epochs=nn_epochs, progress=say, keep=keep
    )
    evaluation.update(hand_length_m=profile.operator.hand_length_m, hand_width_m=profile.width_m)
    return evaluation


@dataclass(frozen=True)
class HandSource:
    """How to load the robot hand in another process: a built-in name, or a URDF and hand YAML."""

    name: str = "allegro_right"
    urdf: str | None = None
    hand_yaml: str | None = None

    def load(self) -> RobotHand:
        if self.urdf is not None and self.hand_yaml is not None:
            return RobotHand.from_files(self.urdf, self.hand_yaml)
        return RobotHand.load(self.name)


def evaluate_operators(
    profiles: Sequence[OperatorProfile],
    hand: HandSource,
    *,
    methods: tuple[str, ...] = METHODS,
    nn_epochs: int | None = None,
    jobs: int = 1,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """:func:`evaluate_operator` for each profile, in order, on up to ``jobs`` processes at once.

    Every operator's evaluation is deterministic and independent of the others, so the results do not
    depend on ``jobs`` (only the reported timings do, when processes share cores). Workers are spawned
    (not forked: torch and BLAS threads do not survive a fork) and print their own progress lines,
    prefixed with the operator's name.
    """
    jobs = max(1, min(jobs, len(profiles)))
    if jobs == 1:
        robot = hand.load()
        return [evaluate_operator(p, robot, methods=methods, nn_epochs=nn_epochs, progress=progress) for p in profiles]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = [pool.submit(_evaluate_operator_job, p, hand, methods, nn_epochs, progress is not None) for p in profiles]
        return [future.result() for future in futures]


def _evaluate_operator_job(
    profile: OperatorProfile, hand: HandSource, methods: tuple[str, ...], nn_epochs: int | None, verbose: bool
) -> dict[str, Any]:
    import sys

    def say(text: str) -> None:
        print(f"[{profile.name}] {text.strip()}", file=sys.stderr, flush=True)

    return evaluate_operator(profile, hand.load(), methods=methods, nn_epochs=nn_epochs, progress=say if verbose else None)


def evaluate_recording(
    recording_path: str | Path,
    calibration_path: str | Path,
    hand: RobotHand,
    *,
    name: str | None = None,
    side: str = "right",
    methods: tuple[str, ...] = METHODS,
    nn_epochs: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The same comparison on a real operator: their workspace recording and their calibration file.

    The recording (``respilot retarget``'s input format: keypoints and/or glove angles) is completed in
    batch, so every method gets the half it reads (glove angles from keypoints by the inverse human
    model, keypoints from angles by the human model of the calibration's HKVM preset). Frames that are
    not usable (non-finite, far outside the human range, degenerate) are left out of the trajectory and
    counted in ``"skipped_frames"``; at least 100 usable frames are required.

    Raises:
        InvalidInputError, CalibrationError: an unreadable recording or calibration, a calibration for
            another robot, or fewer than 100 usable frames.
    """
    from respilot.calibration.file import load_calibration
    from respilot.io.recording import load_recording

    calibration = load_calibration(calibration_path, hand=hand)
    size = calibration.settings.base.human_hand
    human = HumanHand(size.length_m, size.breadth_m)
    recording = load_recording(recording_path).completed(human, side=side)
    frames, skipped = [], 0
    for i in range(len(recording)):
        try:
            frames.append(_complete_frame(recording.frame(i, side=side), human))
        except InvalidInputError:
            skipped += 1
    if len(frames) < MIN_RECORDING_FRAMES:
        raise InvalidInputError(
            f"{recording_path}: only {len(frames)} usable frames of {len(recording)} "
            f"(a workspace needs at least {MIN_RECORDING_FRAMES})"
        )
    label = name or str(calibration.operator.get("name") or Path(recording_path).stem)
    evaluation = evaluate_frames(label, hand, calibration, frames, methods=methods, nn_epochs=nn_epochs, progress=progress)
    evaluation.update(recording=str(recording_path), calibration=str(calibration_path), skipped_frames=skipped)
    return evaluation


def _complete_frame(frame: HandFrame, human: HumanHand) -> HandFrame:
    """A frame with both halves (batch completion leaves a recording with a degenerate frame as it was)."""
    if frame.glove_angles_rad is not None and frame.keypoints_palm_m is not None:
        return frame
    if frame.glove_angles_rad is None:
        from respilot.hands.human_inverse import glove_angles_from_keypoints

        return HandFrame(
            frame.timestamp_s, glove_angles_from_keypoints(frame.keypoints_palm_m, canonical=True), frame.keypoints_palm_m
        )
    return HandFrame(frame.timestamp_s, frame.glove_angles_rad, human.keypoints(frame.glove_angles_rad))


def evaluate_frames(
    name: str,
    hand: RobotHand,
    calibration: Calibration,
    frames: list[HandFrame],
    *,
    methods: tuple[str, ...] = METHODS,
    nn_epochs: int | None = None,
    progress: Callable[[str], None] | None = None,
    keep: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Retarget one operator's trajectory (frames carrying glove angles and keypoints) with each method
    and measure its workspaces. The Joint baseline takes its ranges from these frames' glove angles."""
    say = progress or (lambda text: None)
    angles = np.stack([require_glove_angles(frame, "the workspace evaluation") for frame in frames])
    results: dict[str, Any] = {}
    if keep is not None:
        keep.update(calibration=calibration, sweep=angles)
    for method in methods:
        start = time.perf_counter()
        retargeter = build_method(method, hand, calibration, angles, nn_epochs=nn_epochs)
        built = time.perf_counter()
        if keep is not None:
            keep.setdefault("retargeters", {})[method] = retargeter
        q = np.stack([retargeter.retarget(frame).q for frame in frames])
        done = time.perf_counter()
        joint, tip = joint_workspace(q, hand), fingertip_workspace(q, hand)
        results[method] = {
            "joint_rad4": joint.total,
            "fingertip_cm3": tip.total,
            "joint_per_finger": joint.per_finger,
            "fingertip_per_finger": tip.per_finger,
            "build_s": built - start,
            "ms_per_frame": 1e3 * (done - built) / len(frames),
        }
        say(f"  {LABELS[method]:<14} joint {joint.total:.4f} rad^4  fingertip {tip.total:7.1f} cm^3  ({len(frames)} frames)")
    return {"operator": name, "frames": len(frames), "results": results}
