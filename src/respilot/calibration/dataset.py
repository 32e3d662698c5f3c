"""Per-finger training sets from a recorded calibration (paper section 3.2).

For every sample and every active finger f: the input is the operator's four glove angles of the digit
f, and the target is the finger's residual xi_f = V(q_r[f]) - V(q_o*(q_h)[f]) (Res-GP) or the label
V(q_r[f]) itself (the direct GP baseline), flattened row by row ([cos q1, sin q1, cos q2, ...]). q_o* is
HKVM's output for the sample, solved from a cold start (the retargeter is reset for every sample, so
the dataset does not depend on the order of the poses). A pose trains only the GPs of its active
fingers (partial labelling).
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
from respilot.retarget.hkvm import HKVMRetargeter


@dataclass(frozen=True)
class FingerDataset:
    """Training data of one finger's GP.

    Attributes:
        finger: robot finger (and the glove digit of the same name).
        pose_ids: (m,) the poses that label it.
        inputs_rad: (m, 4) the operator's glove angles of the digit.
        residual_targets: (m, 2|f|) V(label) - V(HKVM) rows, flattened.
        label_targets: (m, 2|f|) V(label) rows, flattened.
    """

    finger: str
    pose_ids: tuple[str, ...]
    inputs_rad: NDArray[np.float64]
    residual_targets: NDArray[np.float64]
    label_targets: NDArray[np.float64]


def base_configurations(samples: tuple[CalibrationSample, ...], hkvm: HKVMRetargeter) -> NDArray[np.float64]:
    """(m, n) HKVM output for each sample, each from a cold start."""
    out = np.empty((len(samples), hkvm.hand.n_joints))
    for i, sample in enumerate(samples):
        hkvm.reset()
        out[i] = hkvm.retarget(sample.frame()).q
    hkvm.reset()
    return out


def build_datasets(samples: tuple[CalibrationSample, ...], hkvm: HKVMRetargeter) -> dict[str, FingerDataset]:
    """One dataset per robot finger; raises if a finger has fewer than three labelled poses."""
    hand = hkvm.hand
    base = base_configurations(samples, hkvm)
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
