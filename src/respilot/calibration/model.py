"""A fitted per-operator calibration: the raw pairs, the per-finger datasets and GP hyperparameters."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.recording import CalibrationSample
from respilot.errors import CalibrationError
from respilot.gp.icm import IcmGP, IcmParameters
from respilot.hands.robot import RobotHand


@dataclass(frozen=True)
class FingerModel:
    """One finger's fitted GP: its training data, hyperparameters and how they were found.

    Attributes:
        finger: robot finger.
        inputs_rad: (m, d) glove angles of the digit.
        targets: (m, T) flattened V rows (residuals for Res-GP, labels for the direct GP).
        parameters: fitted hyperparameters (``mean`` set for the direct GP's constant mean).
        log_marginal_likelihood: at ``parameters`` [nats].
        fitter: ``"lbfgs"`` or ``"adam"``.
        fit_seconds: wall time of the fit [s].
    """

    finger: str
    inputs_rad: NDArray[np.float64]
    targets: NDArray[np.float64]
    parameters: IcmParameters
    log_marginal_likelihood: float
    fitter: str
    fit_seconds: float

    def gp(self) -> IcmGP:
        """The GP with its posterior cached."""
        return IcmGP(self.inputs_rad, self.targets, self.parameters)


@dataclass(frozen=True)
class Calibration:
    """Everything one operator's Res-GP and GP retargeters need, restorable from the file alone.

    Attributes:
        hand_name, joint_names: the robot it was made for.
        library_id, library_digest: the pose library (and its exact file) that was matched.
        operator: who was calibrated (name, hand size, synthetic seed, ...).
        hkvm: the HKVM preset whose outputs the residuals were taken against.
        samples: the raw (operator, robot) pairs.
        residual: per finger, the Res-GP model (zero mean).
        direct: per finger, the direct GP baseline (constant mean).
        created_utc: ISO time stamp.
        warnings: problems found in the recorded data (e.g. two poses matched with the same hand shape).
    """

    hand_name: str
    joint_names: tuple[str, ...]
    library_id: str
    library_digest: str
    operator: dict[str, Any]
    hkvm: dict[str, Any]
    samples: tuple[CalibrationSample, ...]
    residual: dict[str, FingerModel]
    direct: dict[str, FingerModel]
    created_utc: str
    warnings: tuple[str, ...] = ()

    def check_hand(self, hand: RobotHand) -> None:
        """Raise CalibrationError unless this calibration was made for ``hand``."""
        if hand.name != self.hand_name or tuple(hand.joint_names) != tuple(self.joint_names):
            raise CalibrationError(
                f"this calibration is for robot hand {self.hand_name!r} ({len(self.joint_names)} joints), "
                f"not {hand.name!r} ({hand.n_joints} joints)"
            )
        for models in (self.residual, self.direct):
            unknown = [f for f in models if f not in hand.fingers]
            if unknown:
                raise CalibrationError(f"the calibration has GPs for fingers {unknown} that {hand.name!r} lacks")
