"""Per-finger training sets from a recorded calibration (paper section 3.2).

For every sample and every active finger f: the input is the operator's four glove angles of the digit
f, and the target is the finger's residual xi_f = V(q_r[f]) - V(q_base[f]) (Res-GP, Res-NN) or the label
V(q_r[f]) itself (the direct baselines), flattened row by row ([cos q1, sin q1, cos q2, ...]). q_base is
the base retargeter's configuration at the sample (:mod:`respilot.calibration.labels`). A pose trains
only the models of its active fingers (partial labelling).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.recording import CalibrationSample
from respilot.errors import InvalidInputError
from respilot.glove import DIGIT_SLICES
from respilot.gp.icm import MIN_POINTS
from respilot.gp.representation import rows_from_angles
from respilot.hands.robot import RobotHand

__all__ = ["FingerDataset", "build_datasets"]


@dataclass(frozen=True)
class FingerDataset:
    """Training data of one finger's model.

    Attributes:
        finger: robot finger (and the glove digit of the same name).
        pose_ids: (m,) the poses that label it.
        inputs_rad: (m, 4) the operator's glove angles of the digit.
        residual_targets: (m, 2|f|) V(label) - V(base) rows, flattened.
        label_targets: (m, 2|f|) V(label) rows, flattened.
    """

    finger: str
    pose_ids: tuple[str, ...]
    inputs_rad: NDArray[np.float64]
    residual_targets: NDArray[np.float64]
    label_targets: NDArray[np.float64]

    @property
    def base_targets(self) -> NDArray[np.float64]:
        """(m, 2|f|) V(base) rows, flattened: what a residual is added to."""
        return self.label_targets - self.residual_targets


def build_datasets(
    samples: tuple[CalibrationSample, ...], base_q_rad: NDArray[np.float64], hand: RobotHand
) -> dict[str, FingerDataset]:
    """One dataset per robot finger from the samples and their (m, n) base configurations; raises if a
    finger has fewer than three labelled poses or no glove digit of its name."""
    base = np.asarray(base_q_rad, dtype=np.float64)
    if base.shape != (len(samples), hand.n_joints):
        raise InvalidInputError(f"expected ({len(samples)}, {hand.n_joints}) base configurations, got {base.shape}")
    datasets = {}
    for finger, joints in hand.fingers.items():
        if finger not in DIGIT_SLICES:
            raise InvalidInputError(f"robot finger {finger!r} has no glove digit of the same name")
        rows = [i for i, s in enumerate(samples) if finger in s.active_fingers]
        if len(rows) < MIN_POINTS:
            raise InvalidInputError(
                f"finger {finger} has {len(rows)} labelled calibration poses; its GP needs at least {MIN_POINTS}"
            )
        labels = np.stack([samples[i].robot_q_rad[joints] for i in rows])
        label_rows = rows_from_angles(labels).reshape(len(rows), -1)
        base_rows = rows_from_angles(base[rows][:, joints]).reshape(len(rows), -1)
        datasets[finger] = FingerDataset(
            finger=finger,
            pose_ids=tuple(samples[i].pose_id for i in rows),
            inputs_rad=np.stack([samples[i].glove_angles_rad[DIGIT_SLICES[finger]] for i in rows]),
            residual_targets=label_rows - base_rows,
            label_targets=label_rows,
        )
    return datasets
