"""A fitted per-operator calibration: the recorded pairs, their base labels, the settings and the fitted models."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.recording import CalibrationSample
from respilot.config.learned import ResGPConfig
from respilot.errors import CalibrationError
from respilot.hands.robot import RobotHand
from respilot.residual.gp import GPResidual
from respilot.retarget.anchors import BasinAnchors

__all__ = ["Calibration"]


@dataclass(frozen=True)
class Calibration:
    """Everything one operator's Res-GP and GP retargeters need, restorable from the file alone.

    Attributes:
        hand_name, joint_names: the robot it was made for.
        library_id, library_digest: the pose library (and its exact file) that was matched.
        operator: who was calibrated (name, hand size, synthetic seed, ...).
        settings: the Res-GP settings it was made with (base retargeter, labelling, anchoring, GP fit).
        samples: the raw (operator, robot) pairs.
        base_q_rad: (m, n) the base retargeter's configuration at each sample (the residual's reference).
        residual: the Res-GP residual (one zero-mean GP per finger).
        direct: the GP baseline (one constant-mean GP per finger), or None if not fitted.
        created_utc: ISO time stamp.
        warnings: problems found in the recorded data (e.g. two poses matched with the same hand shape).
    """

    hand_name: str
    joint_names: tuple[str, ...]
    library_id: str
    library_digest: str
    operator: dict[str, Any]
    settings: ResGPConfig
    samples: tuple[CalibrationSample, ...]
    base_q_rad: NDArray[np.float64]
    residual: GPResidual
    direct: GPResidual | None
    created_utc: str
    warnings: tuple[str, ...] = ()

    def check_hand(self, hand: RobotHand) -> None:
        """Raise CalibrationError unless this calibration was made for ``hand``."""
        if hand.name != self.hand_name or tuple(hand.joint_names) != tuple(self.joint_names):
            raise CalibrationError(
                f"this calibration is for robot hand {self.hand_name!r} ({len(self.joint_names)} joints), "
                f"not {hand.name!r} ({hand.n_joints} joints)"
            )
        for model in (self.residual, self.direct):
            unknown = [] if model is None else [f for f in model.fingers if f not in hand.fingers]
            if unknown:
                raise CalibrationError(f"the calibration has GPs for fingers {unknown} that {hand.name!r} lacks")

    def anchors(self) -> BasinAnchors:
        """The calibration poses as basin anchors of the base (:mod:`respilot.retarget.anchors`)."""
        return BasinAnchors(np.stack([s.glove_angles_rad for s in self.samples]), self.base_q_rad)
