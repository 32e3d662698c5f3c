"""Glove angles derived from keypoints, low-passed before a residual model reads them.

Where it sits: inside :class:`~respilot.retarget.residual.ResidualRetargeter`, between a frame and the residual
model. A glove reports its angles; a camera reports keypoints, and the residual's angles are then derived by the
inverse human model (:func:`~respilot.hands.human_inverse.glove_angles_from_keypoints`), which amplifies tracking
noise on short bones: 2 mm of noise on each keypoint coordinate gives 5-17 deg RMS per angle from frame to frame
(the distal joints most, their bones are 2 cm long). A residual model reading those angles turns the noise into
joint jumps. The base retargeter reads the keypoints themselves and is not affected.

:class:`DerivedAngleFilter` passes a glove's angles through untouched and low-passes derived ones: a first-order
low-pass on the frames' timestamps, ``a = 1 - exp(-2 pi cutoff dt)``, at :data:`DERIVED_ANGLE_CUTOFF_HZ` (1 Hz: a
0.16 s time constant, half the paper's 0.33 s command filter, which follows it in the data path; deliberate finger
motions in teleoperation are slower than that). White noise at 100 frames/s keeps 18 % of its RMS (30 frames/s: 32
%). The first derived frame, a frame after a gap of more than :data:`RESTART_GAP_S` or back in time starts it again
at that frame's angles.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError
from respilot.frames import HandFrame
from respilot.retarget.base import glove_angles_of

__all__ = ["DERIVED_ANGLE_CUTOFF_HZ", "RESTART_GAP_S", "DerivedAngleFilter"]

DERIVED_ANGLE_CUTOFF_HZ = 1.0
"""Cutoff of the low-pass on glove angles derived from keypoints [Hz]."""
RESTART_GAP_S = 0.5
"""A gap between derived frames longer than this [s] restarts the low-pass at the new frame's angles."""


class DerivedAngleFilter:
    """A frame's glove angles: a glove's as they are, or those derived from its keypoints, low-passed.

    Args:
        cutoff_hz: the low-pass cutoff [Hz] (positive and finite), or None to use derived angles unfiltered.
    """

    def __init__(self, cutoff_hz: float | None = DERIVED_ANGLE_CUTOFF_HZ) -> None:
        if cutoff_hz is not None and not (math.isfinite(cutoff_hz) and cutoff_hz > 0.0):
            raise ConfigError(f"the derived-angle cutoff must be a positive number of Hz or None, got {cutoff_hz!r}")
        self.cutoff_hz = cutoff_hz
        self._value: NDArray[np.float64] | None = None
        self._time_s = 0.0

    def reset(self) -> None:
        """Forget the filter's state: the next derived frame starts it again."""
        self._value = None

    def angles(self, frame: HandFrame) -> NDArray[np.float64]:
        """(20,) glove angles [rad] for ``frame``."""
        angles = glove_angles_of(frame)
        if frame.glove_angles_rad is not None or self.cutoff_hz is None:
            return angles
        dt_s = frame.timestamp_s - self._time_s
        if self._value is not None and dt_s == 0.0:  # the same instant again: the filtered value stands
            return self._value.copy()
        if self._value is None or not 0.0 < dt_s <= RESTART_GAP_S:
            self._value = np.array(angles, dtype=np.float64)
        else:
            self._value = self._value + (1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz * dt_s)) * (angles - self._value)
        self._time_s = frame.timestamp_s
        return self._value.copy()
