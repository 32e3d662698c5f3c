"""Everyday human hand poses as glove angles, and minimum-jerk motion between them.

The open hand, the relaxed hand, a fist, spread fingers and a thumb-finger tip pinch (solved on the
parametric hand so that the tips really meet): where an operator's motion starts and ends. Used by the
benchmark trajectory, the calibration's labelling (a calibration pose reached from an open hand and
from a fist) and the tests.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from respilot.glove import DIGIT_SLICES, HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.hands.human import HumanHand

__all__ = ["FIST", "OPEN", "RELAXED", "SPREAD", "min_jerk", "min_jerk_path", "pinch_pose", "pose_deg"]

_TIP = {"index": 8, "middle": 12, "ring": 16, "pinky": 20}


def pose_deg(thumb: tuple[float, ...], fingers: dict[str, tuple[float, ...]]) -> NDArray[np.float64]:
    """(20,) glove angles [rad] from the thumb's and some digits' four angles in degrees (others zero)."""
    angles = np.zeros(N_GLOVE_ANGLES)
    angles[DIGIT_SLICES["thumb"]] = thumb
    for digit, values in fingers.items():
        angles[DIGIT_SLICES[digit]] = values
    return np.deg2rad(angles)


RELAXED = pose_deg((10, 5, 15, 10), {d: (0, 20, 25, 15) for d in ("index", "middle", "ring", "pinky")})
OPEN = pose_deg((15, -10, 0, 0), {d: (0, 0, 5, 0) for d in ("index", "middle", "ring", "pinky")})
FIST = pose_deg((-5, 30, 50, 45), {d: (0, 85, 95, 60) for d in ("index", "middle", "ring", "pinky")})
SPREAD = pose_deg(
    (45, -15, 0, 0), {"index": (25, 5, 5, 0), "middle": (5, 5, 5, 0), "ring": (-12, 5, 5, 0), "pinky": (-25, 5, 5, 0)}
)
for _pose in (RELAXED, OPEN, FIST, SPREAD):
    _pose.flags.writeable = False  # shared constants


@lru_cache(maxsize=8)
def pinch_pose(finger: str, hand_length_m: float = 0.19, hand_breadth_m: float = 0.085) -> NDArray[np.float64]:
    """Glove angles of a thumb-``finger`` tip pinch on a hand of this size, other fingers relaxed.

    Solved by least squares on the human model within the human range of motion, regularised toward
    the relaxed hand so the rest of the pose stays natural.
    """
    hand = HumanHand(hand_length_m, hand_breadth_m)
    free = np.r_[np.arange(4), np.arange(DIGIT_SLICES[finger].start, DIGIT_SLICES[finger].stop)]
    lower, upper = HUMAN_RANGE_RAD[free, 0], HUMAN_RANGE_RAD[free, 1]
    base = RELAXED.copy()
    tip = _TIP[finger]

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        angles = base.copy()
        angles[free] = x
        keypoints = hand.keypoints(angles)
        return np.r_[(keypoints[4] - keypoints[tip]) / 0.01, 0.05 * (x - base[free])]

    start = np.clip(base[free] + np.deg2rad(20.0), lower, upper)
    solution = least_squares(residual, start, bounds=(lower, upper), xtol=1e-10, ftol=1e-10)
    pose = base.copy()
    pose[free] = solution.x
    pose.flags.writeable = False  # cached: shared by every caller with these arguments
    return pose


def min_jerk(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """The minimum-jerk profile s^3 (10 - 15 s + 6 s^2) of a motion's progress s in [0, 1]."""
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def min_jerk_path(start_rad: NDArray[np.float64], end_rad: NDArray[np.float64], n_frames: int) -> NDArray[np.float64]:
    """(n_frames, 20) glove angles moving from ``start_rad`` to ``end_rad`` with minimum jerk (the last is ``end_rad``)."""
    s = min_jerk(np.arange(1, n_frames + 1) / n_frames)[:, None]
    path = np.asarray(start_rad) + s * (np.asarray(end_rad) - np.asarray(start_rad))
    path[-1] = end_rad  # exactly, not to within a rounding
    return path
