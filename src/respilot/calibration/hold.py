"""Is the operator's hand at rest, and was a hold steady? The thresholds of guided calibration.

Where this sits: between the glove (or tracker) frames and :class:`~respilot.calibration.guided.GuidedCalibration`,
which asks :class:`RestDetector` whether the hand has come to rest before it collects a pose, and
:func:`hold_spread_deg` whether the collected second was steady enough to keep. Everything is measured in
glove angles (:mod:`respilot.glove`), so every threshold is degrees of finger motion; frames that carry only
keypoints (a camera) get their angles from the inverse human model.

Why these numbers, in terms of a hand (none is tuned to a test):

* :data:`REST_RANGE_DEG` = 3 deg over :data:`REST_WINDOW_S` = 0.3 s: a finger moved on purpose turns tens to
  hundreds of degrees a second (a one-second reach of 60 deg peaks near 110 deg/s), so it covers far more than
  3 deg in 0.3 s; a finger held still moves by physiological tremor (8-12 Hz, well under a degree at the
  joints) and slow drift (a degree or two a second), which stay within 3 deg. The window is short so the
  wait ends about a third of a second after the hand stops.
* :data:`HOLD_WINDOW_S` = 1.0 s: the pose is the mean of one second of frames (120 frames of a 120 Hz glove),
  which averages tremor and sensor noise away.
* :data:`STEADY_STD_DEG` = 1.5 deg: the hold is kept when no glove angle's standard deviation over that second
  exceeds 1.5 deg. That is half the few degrees by which a person misses a pose anyway (the synthetic
  operators' 3 deg matching error) and a seventh of the shortest GP lengthscale respilot fits (0.2 rad =
  11 deg), so a kept hold is as good as the operator's matching; a hand that sags by 8 deg in the second
  (standard deviation 2.3 deg) is asked to hold again.
* :data:`RESPONSE_S` = 0.5 s: after "hold again" the wait ignores the first half second, the time a person
  takes to react to a message (0.2-0.5 s), so a hand that is about to readjust is not taken as it starts to.
* :data:`STILL_START_S` = 8 s: after a prompt the wait needs the hand to move first, so the previous pose is
  not taken for the new one. Reading an instruction and starting to move takes a person one to three seconds;
  a hand that stays still for 8 s after a prompt is taken to be in the pose already (a redo of the pose it
  holds, or two similar poses in a row).
* :data:`POSE_TIMEOUT_S` = 30 s: a pose not taken within this long is prompted again (with the reason).
* :data:`MAX_FRAME_GAP_S` = 0.2 s: frames further apart mean the glove dropped out; the wait starts over.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.glove import GLOVE_CHANNELS

__all__ = [
    "HOLD_WINDOW_S",
    "MAX_FRAME_GAP_S",
    "POSE_TIMEOUT_S",
    "RESPONSE_S",
    "REST_RANGE_DEG",
    "REST_WINDOW_S",
    "STEADY_STD_DEG",
    "STILL_START_S",
    "HoldThresholds",
    "RestDetector",
    "frame_angles_rad",
    "hold_spread_deg",
]

REST_WINDOW_S = 0.3
REST_RANGE_DEG = 3.0
HOLD_WINDOW_S = 1.0
STEADY_STD_DEG = 1.5
STILL_START_S = 8.0
RESPONSE_S = 0.5
POSE_TIMEOUT_S = 30.0
MAX_FRAME_GAP_S = 0.2


@dataclass(frozen=True)
class HoldThresholds:
    """The thresholds of guided calibration (defaults: the module constants, reasoned in its docstring).

    Attributes:
        rest_window_s, rest_range_deg: the hand is at rest when no glove angle moved more than
            ``rest_range_deg`` (peak to peak) over the last ``rest_window_s``.
        hold_window_s: how long a hold is collected and averaged.
        steady_std_deg: a hold is kept when every glove angle's standard deviation over it is at most this.
        response_s: after a rejected hold, how long the wait ignores the hand (the operator reacting).
        still_start_s: a hand still this long after a prompt is taken to be in the pose already.
        pose_timeout_s: a pose not taken this long after its prompt is prompted again.
        max_frame_gap_s: frames further apart than this restart the wait.
    """

    rest_window_s: float = REST_WINDOW_S
    rest_range_deg: float = REST_RANGE_DEG
    hold_window_s: float = HOLD_WINDOW_S
    steady_std_deg: float = STEADY_STD_DEG
    still_start_s: float = STILL_START_S
    response_s: float = RESPONSE_S
    pose_timeout_s: float = POSE_TIMEOUT_S
    max_frame_gap_s: float = MAX_FRAME_GAP_S

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise InvalidInputError(f"hold threshold {name} must be a positive number, got {value!r}")
        if self.pose_timeout_s <= self.hold_window_s + self.rest_window_s:
            raise InvalidInputError(
                f"pose_timeout_s ({self.pose_timeout_s} s) must exceed a rest window and a hold "
                f"({self.rest_window_s + self.hold_window_s} s)"
            )


def frame_angles_rad(
    glove_angles_rad: NDArray[np.float64] | None, keypoints_palm_m: NDArray[np.float64] | None
) -> NDArray[np.float64]:
    """The (20,) glove angles of a frame: its own, else from its keypoints by the inverse human model."""
    if glove_angles_rad is not None:
        return np.asarray(glove_angles_rad, dtype=np.float64)
    if keypoints_palm_m is None:
        raise InvalidInputError("a calibration frame needs glove angles, keypoints or both")
    from respilot.hands.human_inverse import glove_angles_from_keypoints

    return np.asarray(glove_angles_from_keypoints(np.asarray(keypoints_palm_m, dtype=np.float64), canonical=True))


def hold_spread_deg(angles_rad: NDArray[np.float64]) -> tuple[float, str]:
    """The largest per-channel standard deviation [deg] of (N, 20) glove angles, and that channel's name."""
    std_deg = np.rad2deg(np.std(np.asarray(angles_rad, dtype=np.float64), axis=0))
    worst = int(np.argmax(std_deg))
    return float(std_deg[worst]), GLOVE_CHANNELS[worst]


class RestDetector:
    """Whether the hand has been at rest over the last ``rest_window_s``: a sliding window of glove angles.

    ``push`` each frame (times increasing); :attr:`at_rest` is True once the window spans ``rest_window_s``
    and no angle moved more than ``rest_range_deg`` in it; :attr:`moving` is True when one did.
    """

    def __init__(self, thresholds: HoldThresholds) -> None:
        self.window_s = thresholds.rest_window_s
        self.range_rad = float(np.deg2rad(thresholds.rest_range_deg))
        self._frames: deque[tuple[float, NDArray[np.float64]]] = deque()
        self.range_deg = 0.0
        self.at_rest = False
        self.moving = False

    def clear(self) -> None:
        self._frames.clear()
        self.range_deg, self.at_rest, self.moving = 0.0, False, False

    def push(self, t_s: float, angles_rad: NDArray[np.float64]) -> None:
        frames = self._frames
        frames.append((t_s, angles_rad))
        # keep one frame at or before the window's start, so the window spans it fully
        while len(frames) > 1 and frames[1][0] <= t_s - self.window_s:
            frames.popleft()
        stacked = np.stack([a for _, a in frames])
        spread = float(np.max(np.ptp(stacked, axis=0)))
        self.range_deg = float(np.rad2deg(spread))
        self.moving = spread > self.range_rad
        self.at_rest = not self.moving and t_s - frames[0][0] >= self.window_s - 1e-9
