"""Res-GP: HKVM plus a per-finger residual Gaussian process (paper section 3.2, Algorithm 2 lines 2-7).

    q_d[f] = a( V(q_o*[f]) + xi_f*(q_h[f]) ),  clipped to the joint limits

with q_o* from HKVM (warm-started), xi_f* the posterior mean of finger f's residual GP at the
operator's digit angles and a() the per-row atan2. In the data path: HandFrame -> HKVM -> residual ->
q_d (then constraints and the filter). Frames that carry only keypoints get their glove angles from the
inverse human model.
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.model import Calibration
from respilot.frames import HandFrame
from respilot.gp.representation import angles_from_rows, rows_from_angles
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, RetargetResult, Status, glove_angles_of
from respilot.retarget.finger_gps import FingerGPSet
from respilot.retarget.hkvm import HKVMConfig, HKVMRetargeter


class ResGPRetargeter(Retargeter):
    """Res-GP for one operator, restored from their :class:`~respilot.calibration.model.Calibration`."""

    name = "resgp"
    needs_glove_angles = True

    def __init__(self, hand: RobotHand, calibration: Calibration) -> None:
        super().__init__(hand)
        calibration.check_hand(hand)
        self.calibration = calibration
        self.hkvm = HKVMRetargeter(hand, HKVMConfig.from_dict(calibration.hkvm, source="calibration hkvm"))
        self.gps = FingerGPSet(hand, calibration.residual)
        self._q_previous = self.hkvm.previous_q

    def reset(self) -> None:
        self.hkvm.reset()
        self._q_previous = self.hkvm.previous_q

    def residual_configuration(self, q_base: NDArray[np.float64], glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """q_d from a base configuration and the operator's glove angles (no clipping)."""
        means = self.gps.predict(glove_angles_rad)
        q = q_base.copy()
        for i, joints in enumerate(self.gps.joint_slices):
            q[joints] = angles_from_rows(rows_from_angles(q_base[joints]) + self.gps.output_rows(means, i))
        return q

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        angles = glove_angles_of(frame)
        base = self.hkvm.retarget(frame)
        q = self.residual_configuration(base.q, angles)
        status, message = base.status, base.message
        if not np.isfinite(q).all():
            q, status, message = self._q_previous, Status.HELD, "residual GP returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        return RetargetResult(q, status, base.cost, base.n_evals, (time.perf_counter() - start) * 1e3, message)
