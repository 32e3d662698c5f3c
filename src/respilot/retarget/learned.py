"""The direct GP baseline of the paper: a per-finger GP from digit angles to the robot finger's V rows.

    q_d[f] = a( m_f + k*^T K_sigma^-1 (V_labels - m_f) ),  clipped to the joint limits

with a constant mean m_f, the same kernel and representation as Res-GP, and no base retargeter. It
learns only from the calibration poses, which is why it overfits them (paper section 5.2).
"""

from __future__ import annotations

import time

import numpy as np

from respilot.calibration.model import Calibration
from respilot.frames import HandFrame
from respilot.gp.representation import angles_from_rows
from respilot.hands.robot import RobotHand
from respilot.retarget.base import Retargeter, RetargetResult, Status, glove_angles_of
from respilot.retarget.finger_gps import FingerGPSet


class GPRetargeter(Retargeter):
    """The direct GP retargeter for one operator's calibration."""

    name = "gp"
    needs_glove_angles = True

    def __init__(self, hand: RobotHand, calibration: Calibration) -> None:
        super().__init__(hand)
        calibration.check_hand(hand)
        self.calibration = calibration
        self.gps = FingerGPSet(hand, calibration.direct)
        self._rest = hand.clip(np.zeros(hand.n_joints))
        self._q_previous = self._rest.copy()

    def reset(self) -> None:
        self._q_previous = self._rest.copy()

    def retarget(self, frame: HandFrame) -> RetargetResult:
        start = time.perf_counter()
        means = self.gps.predict(glove_angles_of(frame))
        q = self._rest.copy()
        for i, joints in enumerate(self.gps.joint_slices):
            q[joints] = angles_from_rows(self.gps.output_rows(means, i))
        status, message = Status.CONVERGED, ""
        if not np.isfinite(q).all():
            q, status, message = self._q_previous, Status.HELD, "GP returned a non-finite configuration"
        q = self.hand.clip(q)
        self._q_previous = q
        return RetargetResult(q, status, float("nan"), 0, (time.perf_counter() - start) * 1e3, message)
