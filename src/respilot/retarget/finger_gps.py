"""Per-finger GP posterior means, evaluated for all fingers in one fused step.

Res-GP and the direct GP baseline both evaluate one GP per robot finger on the operator's digit angles.
The per-frame cost is numpy call overhead, not arithmetic (n <= 24 poses), so the fingers are stacked:
inputs, inverse lengthscales and cached alphas are zero-padded to common sizes (padded poses have zero
alpha, padded inputs zero inverse lengthscale), and one set of array operations serves all fingers.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.model import FingerModel
from respilot.glove import DIGIT_SLICES
from respilot.hands.robot import RobotHand

_TWO_PI = 2.0 * np.pi


class FingerGPSet:
    """The posterior means of one GP per finger.

    Attributes:
        fingers: finger names, in evaluation order.
        joint_slices: each finger's joints in the robot configuration.
        digit_slices: each finger's digit in the glove angles.
    """

    def __init__(self, hand: RobotHand, models: Mapping[str, FingerModel]) -> None:
        self.fingers = tuple(models)
        self.joint_slices = tuple(hand.finger_slice(f) for f in self.fingers)
        self.digit_slices = tuple(DIGIT_SLICES[f] for f in self.fingers)
        gps = [models[f].gp() for f in self.fingers]
        k = len(gps)
        n = max(gp.inputs.shape[0] for gp in gps)
        d = max(gp.inputs.shape[1] for gp in gps)
        t = max(gp.alpha.shape[1] for gp in gps)
        self._inputs = np.zeros((k, n, d))
        self._inverse_lengthscales = np.zeros((k, 1, d))
        self._alpha = np.zeros((k, n, t))
        self._mean = np.zeros((k, t))
        self._outputs = [gp.alpha.shape[1] for gp in gps]
        for i, gp in enumerate(gps):
            m, di = gp.inputs.shape
            self._inputs[i, :m, :di] = gp.inputs
            self._inverse_lengthscales[i, 0, :di] = 1.0 / gp.parameters.lengthscales_rad
            self._alpha[i, :m, : self._outputs[i]] = gp.alpha
            if gp.parameters.mean is not None:
                self._mean[i, : self._outputs[i]] = gp.parameters.mean
        self._digit_index = np.array([np.arange(20)[s] for s in self.digit_slices])
        self._uniform = all(o == self._outputs[0] for o in self._outputs) and self._digit_index.shape[1] == d

    def predict(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """(fingers, T) posterior means at the (20,) glove angles (rows beyond a finger's T are zero)."""
        x = glove_angles_rad[self._digit_index]  # (k, d)
        if not self._uniform:
            x = np.pad(x, ((0, 0), (0, self._inputs.shape[2] - x.shape[1])))
        difference = x[:, None, :] - self._inputs
        # wrap into [-pi, pi): only the square enters the kernel
        difference = np.remainder(difference + np.pi, _TWO_PI) - np.pi
        difference *= self._inverse_lengthscales
        row = np.exp(-0.5 * np.einsum("knd,knd->kn", difference, difference))
        return np.einsum("kn,knt->kt", row, self._alpha) + self._mean

    def output_rows(self, means: NDArray[np.float64], finger: int) -> NDArray[np.float64]:
        """Finger ``finger``'s mean as (|f|, 2) V rows."""
        return means[finger, : self._outputs[finger]].reshape(-1, 2)
