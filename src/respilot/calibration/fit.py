"""Fit one operator's calibration: base labels, per-finger datasets, then a GP per finger (Algorithm 3).

    samples (the operator matching each pose) --base labels--> datasets --GP fit--> Calibration

The settings (:class:`~respilot.config.ResGPConfig`: the base, how poses are labelled, the GP fitter) are
stored in the calibration, so the file alone restores the same retargeter.
"""

from __future__ import annotations

import datetime
from collections.abc import Callable
from typing import Any

import numpy as np

from respilot.calibration.dataset import FingerDataset, build_datasets
from respilot.calibration.labels import base_labels, labelling_base
from respilot.calibration.model import Calibration
from respilot.calibration.poses import PoseLibrary
from respilot.calibration.recording import CalibrationSample
from respilot.config.learned import ResGPConfig
from respilot.config.load import method_of, validated
from respilot.hands.robot import RobotHand
from respilot.residual.gp import GPResidual, fit_finger_gp

__all__ = [
    "CONFLICT_INPUT_RAD",
    "CONFLICT_LABEL_RAD",
    "REPRODUCTION_RAD",
    "calibrate",
    "conflicting_poses",
    "coverage_warnings",
    "unreproduced_poses",
]

CONFLICT_INPUT_RAD = 0.05
CONFLICT_LABEL_RAD = 0.1
REPRODUCTION_RAD = 0.05
"""A calibration pose whose label the fitted residual misses by more than this (any joint) gets a warning."""


def conflicting_poses(datasets: dict[str, FingerDataset]) -> list[str]:
    """Pairs of poses a finger's GP cannot tell apart: the operator's digit angles within 0.05 rad
    (about 3 deg) of each other, the robot labels more than 0.1 rad apart. The GP averages such labels,
    so neither pose is reproduced; the operator should redo one of them."""
    messages = []
    for finger, data in datasets.items():
        inputs = data.inputs_rad
        labels = data.label_targets.reshape(len(inputs), -1, 2)
        angles = np.arctan2(labels[..., 1], labels[..., 0])
        for i in range(len(inputs)):
            for j in range(i + 1, len(inputs)):
                gap = np.abs(np.angle(np.exp(1j * (inputs[i] - inputs[j])))).max()
                label_gap = np.abs(angles[i] - angles[j]).max()
                if gap < CONFLICT_INPUT_RAD and label_gap > CONFLICT_LABEL_RAD:
                    messages.append(
                        f"{finger}: poses {data.pose_ids[i]} and {data.pose_ids[j]} were matched with the same hand shape "
                        f"({np.rad2deg(gap):.1f} deg apart) but ask for robot configurations {label_gap:.2f} rad apart; "
                        "redo one of them"
                    )
    return messages


def unreproduced_poses(datasets: dict[str, FingerDataset], residual: GPResidual) -> list[str]:
    """Poses whose labels the fitted GPs miss by more than :data:`REPRODUCTION_RAD` on their finger.

    The GP cannot tell poses apart that the operator matched with nearly the same digit angles (closer than
    about its shortest lengthscale, 0.2 rad), and averages their corrections; the operator should redo one
    of them with a more distinct hand shape."""
    messages = []
    for finger, data in datasets.items():
        gp = residual.models[finger].gp()
        base = data.base_targets.reshape(len(data.pose_ids), -1, 2)
        labels = data.label_targets.reshape(len(data.pose_ids), -1, 2)
        fitted = base + gp.predict_mean_batch(data.inputs_rad).reshape(base.shape)
        error = np.abs(
            np.angle(np.exp(1j * (np.arctan2(fitted[..., 1], fitted[..., 0]) - np.arctan2(labels[..., 1], labels[..., 0]))))
        )
        worst = error.max(axis=1)
        for i in np.flatnonzero(worst > REPRODUCTION_RAD):
            gaps = np.abs(np.angle(np.exp(1j * (data.inputs_rad - data.inputs_rad[i])))).max(axis=1)
            gaps[i] = np.inf
            nearest = data.pose_ids[int(np.argmin(gaps))]
            messages.append(
                f"{finger}: pose {data.pose_ids[i]} is reproduced only within {worst[i]:.2f} rad; the finger's nearest pose, "
                f"{nearest}, was matched {np.rad2deg(gaps.min()):.0f} deg away, and poses matched with similar hand shapes "
                "are averaged: redo one of them with a more distinct shape"
            )
    return messages


def coverage_warnings(samples: tuple[CalibrationSample, ...], library: PoseLibrary) -> list[str]:
    """Poses of the library that were not recorded, and poses recorded more than once."""
    ids = [s.pose_id for s in samples]
    messages = []
    missing = [p.id for p in library.poses if p.id not in ids]
    if missing:
        recorded = len(library) - len(missing)
        messages.append(
            f"calibrated on {recorded} of the library's {len(library)} poses; missing: {', '.join(missing)} "
            "(the fingers they label reach less of the robot's workspace)"
        )
    for pose_id in dict.fromkeys(ids):
        count = ids.count(pose_id)
        if count > 1:
            messages.append(f"pose {pose_id} was recorded {count} times; its GPs average the takes (keep the best one)")
    return messages


def calibrate(
    samples: tuple[CalibrationSample, ...],
    hand: RobotHand,
    library: PoseLibrary,
    *,
    operator: dict[str, Any],
    settings: ResGPConfig | None = None,
    direct_gp: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Calibration:
    """Label the samples with the base, build the per-finger datasets and fit the Res-GP models (and, with
    ``direct_gp``, the GP baseline's with the same fitter).

    Args:
        samples: the operator's matched poses (``SyntheticOperator.calibrate``, a recording, ...).
        hand, library: the robot and the pose library the samples are for.
        operator: who was calibrated (stored in the file).
        settings: Res-GP settings (default: the ``resgp`` defaults; ``load_config("resgp_paper")`` for the paper's).
        progress: called with a line of text per step.
    """
    library.check_hand(hand)
    settings = validated(settings if settings is not None else ResGPConfig())
    say = progress or (lambda text: None)
    say(f"labelling {len(samples)} poses with the {method_of(settings.base)} base ({settings.labels})")
    labels = base_labels(samples, labelling_base(settings.base, hand), settings.labels)
    datasets = build_datasets(samples, labels.q_rad, hand)
    warnings = coverage_warnings(samples, library) + conflicting_poses(datasets)
    residual, direct = {}, {}
    for finger, data in datasets.items():
        say(f"fitting {finger} ({len(data.pose_ids)} poses)")
        residual[finger] = fit_finger_gp(finger, data.inputs_rad, data.residual_targets, settings.gp, constant_mean=False)
        if direct_gp:
            direct[finger] = fit_finger_gp(finger, data.inputs_rad, data.label_targets, settings.gp, constant_mean=True)
    fitted = GPResidual(residual)
    warnings += unreproduced_poses(datasets, fitted)
    return Calibration(
        hand_name=hand.name,
        joint_names=hand.joint_names,
        library_id=library.id,
        library_digest=library.digest,
        operator=dict(operator),
        settings=settings,
        samples=tuple(samples),
        base_q_rad=labels.q_rad,
        residual=fitted,
        direct=GPResidual(direct) if direct_gp else None,
        warnings=tuple(warnings),
        created_utc=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    )
