"""Keeping a base retargeter in the basin the calibration labelled, near the calibration poses.

The vector-matching cost (paper eq. 1) has several local minima: a finger's twist at either limit with a
small flexion of either sign, the thumb tucked in or held out. A residual learnt at a calibration pose
corrects the base configuration the pose was labelled with; if the operator's motion brings the
warm-started base into another basin at that pose, the residual corrects the wrong configuration (a pose
reached from a fist came out up to 0.5 rad off). So, besides the warm-started solve, every
``every_frames`` frames and whenever the calibration pose nearest to the operator's hand changes, the base
is solved once more from the nearest pose's calibrated base configuration, and that solution is taken
when its cost is at most ``(1 + tie_rel)`` times the warm-started one (a basin at least as good as the
tracked one, preferring the calibrated one in a tie). At a calibration pose the base then reaches the
labelled configuration whatever path led there; between poses the warm start still tracks the operator.
A base with tracking-loss recovery switched on (``recovery`` of its settings) is not restarted in the
other basin but blended to it over the recovery's ``blend_s``, so anchoring makes no step either.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.config.learned import AnchorOptions
from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import N_GLOVE_ANGLES
from respilot.retarget.base import RetargetResult, Status, WarmStartedRetargeter

__all__ = ["SWITCH_RAD", "AnchorCheck", "BasinAnchors"]

SWITCH_RAD = 0.05
"""An anchored solution further than this from the warm-started one (any joint) counts as a basin switch."""


@dataclass(frozen=True)
class BasinAnchors:
    """Calibration poses as anchors: the operator's glove angles and the base configuration each was labelled with.

    Attributes:
        glove_angles_rad: (m, 20) the operator's angles at the calibration poses.
        base_q_rad: (m, n) the base retargeter's configuration at each pose (the residual's reference).
    """

    glove_angles_rad: NDArray[np.float64]
    base_q_rad: NDArray[np.float64]

    def __post_init__(self) -> None:
        angles, base = np.asarray(self.glove_angles_rad, dtype=np.float64), np.asarray(self.base_q_rad, dtype=np.float64)
        if angles.ndim != 2 or angles.shape[1] != N_GLOVE_ANGLES or base.ndim != 2 or len(base) != len(angles) or not len(angles):
            raise InvalidInputError(
                f"anchors need (m, {N_GLOVE_ANGLES}) angles and (m, n) configurations, got {angles.shape}, {base.shape}"
            )
        if not (np.isfinite(angles).all() and np.isfinite(base).all()):
            raise InvalidInputError("anchor angles and configurations must be finite")
        object.__setattr__(self, "glove_angles_rad", angles)
        object.__setattr__(self, "base_q_rad", base)

    def nearest(self, glove_angles_rad: NDArray[np.float64]) -> int:
        """Index of the anchor nearest to these (20,) angles (sum of wrapped absolute differences)."""
        difference = np.abs(self.glove_angles_rad - glove_angles_rad)
        difference = np.minimum(difference, 2.0 * np.pi - np.mod(difference, 2.0 * np.pi))
        return int(np.argmin(difference.sum(axis=1)))


class AnchorCheck:
    """The per-frame anchoring of one warm-started base (state: frames since the last check, the nearest pose).

    Args:
        anchors: the calibrated poses.
        options: how often and with which preference.
    """

    def __init__(self, anchors: BasinAnchors, options: AnchorOptions) -> None:
        self.anchors = anchors
        self.options = options
        self.switches = 0
        """How many times the anchored solution moved the base to another basin (since construction)."""
        self.reset()

    def reset(self) -> None:
        self._since = self.options.every_frames  # check on the first frame
        self._nearest = -1

    def apply(
        self, base: WarmStartedRetargeter, frame: HandFrame, glove_angles_rad: NDArray[np.float64], result: RetargetResult
    ) -> RetargetResult:
        """The base's result for ``frame``, replaced by the anchored solve when that is due and no worse."""
        nearest = self.anchors.nearest(glove_angles_rad)
        self._since += 1
        if self._since < self.options.every_frames and nearest == self._nearest:
            return result
        self._since, self._nearest = 0, nearest
        anchored = base.solve_from(frame, self.anchors.base_q_rad[nearest])
        n_evals = result.n_evals + anchored.n_evals
        no_worse = result.status is Status.HELD or anchored.cost <= result.cost * (1.0 + self.options.tie_rel)
        if anchored.status is Status.HELD or not no_worse:
            return result._replace(n_evals=n_evals)
        if np.abs(anchored.q - result.q).max() > SWITCH_RAD:
            self.switches += 1
            blend_to = getattr(base, "blend_to", None)  # a base with tracking-loss recovery moves there smoothly
            if blend_to is not None and blend_to(anchored.q, frame.timestamp_s):
                return result._replace(n_evals=n_evals, time_ms=result.time_ms + anchored.time_ms)
        base.restart_at(anchored.q)
        return anchored._replace(n_evals=n_evals, time_ms=result.time_ms + anchored.time_ms)
