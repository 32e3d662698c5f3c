"""Fit one operator's calibration: datasets from the recorded pairs, then a GP per finger (Algorithm 3)."""

from __future__ import annotations

import datetime
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from respilot.calibration.dataset import FingerDataset, build_datasets
from respilot.calibration.model import Calibration, FingerModel
from respilot.calibration.poses import PoseLibrary
from respilot.calibration.recording import CalibrationSample
from respilot.errors import ConfigError
from respilot.gp.icm import fit_adam, fit_lbfgs
from respilot.hands.robot import RobotHand
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter

FITTERS = ("lbfgs", "adam")
CONFLICT_INPUT_RAD = 0.05
CONFLICT_LABEL_RAD = 0.1


def conflicting_poses(datasets: dict[str, FingerDataset], hand: RobotHand) -> list[str]:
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


def fit_finger(finger: str, inputs: Any, targets: Any, *, fitter: str, constant_mean: bool, seed: int) -> FingerModel:
    """Fit one finger's GP with the named fitter (``lbfgs``: fast default; ``adam``: the paper's)."""
    if fitter not in FITTERS:
        raise ConfigError(f"GP fitter must be one of {FITTERS}, got {fitter!r}")
    start = time.perf_counter()
    fit = fit_lbfgs if fitter == "lbfgs" else fit_adam
    parameters, value = fit(inputs, targets, constant_mean=constant_mean, seed=seed)
    return FingerModel(finger, inputs, targets, parameters, value, fitter, time.perf_counter() - start)


def calibrate(
    samples: tuple[CalibrationSample, ...],
    hand: RobotHand,
    library: PoseLibrary,
    *,
    operator: dict[str, Any],
    hkvm_config: HKVMConfig | None = None,
    fitter: str = "lbfgs",
    seed: int = 0,
    direct_gp: bool = True,
    progress: Callable[[str], None] | None = None,
) -> Calibration:
    """Build the per-finger datasets and fit the Res-GP (and, with ``direct_gp``, the GP baseline) models."""
    library.check_hand(hand)
    config = hkvm_config if hkvm_config is not None else HKVMConfig.from_preset("hkvm")
    datasets = build_datasets(samples, HKVMRetargeter(hand, config))
    warnings = conflicting_poses(datasets, hand)
    residual, direct = {}, {}
    for finger, data in datasets.items():
        if progress is not None:
            progress(f"fitting {finger} ({len(data.pose_ids)} poses)")
        residual[finger] = fit_finger(
            finger, data.inputs_rad, data.residual_targets, fitter=fitter, constant_mean=False, seed=seed
        )
        if direct_gp:
            direct[finger] = fit_finger(finger, data.inputs_rad, data.label_targets, fitter=fitter, constant_mean=True, seed=seed)
    return Calibration(
        hand_name=hand.name,
        joint_names=hand.joint_names,
        library_id=library.id,
        library_digest=library.digest,
        operator=dict(operator),
        hkvm=config.to_dict(),
        samples=tuple(samples),
        residual=residual,
        direct=direct,
        warnings=tuple(warnings),
        created_utc=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    )
