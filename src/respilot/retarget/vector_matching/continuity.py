"""Tracking-loss recovery of a warm-started vector-matching retargeter: fresh solves and a smooth move.

In the data path: HandFrame -> (warm-started solve of eq. 1) -> this -> q_o*. The warm start tracks one
basin of eq. 1; when the operator's motion makes another basin clearly better (the tracked one lost the
hand), the warm start does not notice. :class:`BasinRecovery` decides, every ``every_frames`` frames and
whenever the tracked cost rises by more than the margin since the last check, whether a fresh solve (from
the cold-start seeds, without the temporal term) is in another basin with an eq.-1 cost below
``(1 - margin_rel)`` times the tracked one; if so the retargeter keeps warm-starting both solutions and
outputs ``q_tracked + s (q_fresh - q_tracked)``, ``s`` a smoothstep of the time since the decision over
``blend_s`` (from the frames' timestamps, and at most ``ceil(100 Hz x blend_s)`` frames, so the move
ends within 100 ms even when timestamps stall), then continues from the fresh solution alone.

Thresholds (``respilot.config.vector_matching.Recovery`` and ``Continuity``), from the shipped calibration
poses on the default human model (19 cm x 8.5 cm) and the robot's joint limits, not from any evaluation
sequence:

- the margin, 10 %: solving each calibration pose from its optimum with one abduction mirrored finds three
  distinct mirrored optima, 2.5 %, 10.4 % and 11.2 % costlier than the optimum; going from each
  calibration pose to the next in 1 s at 100 Hz, the optimum's cost changes by a median 4.2 % over the
  10 frames a blend lasts. A basin 10 % cheaper is so clearly better, and stays better while the blend
  runs, and a near-tie (the 2.5 % pair) is left alone rather than blended back and forth;
- a different basin: a joint more than 0.05 rad apart (the anchors' basin-switch distance);
- the temporal weight w = 0.05 m^2/rad^2: on the straight paths from each calibration pose's optimum to
  its mirrored-abduction optimum the largest eq.-1 gradient component is 0.034 m^2/rad; a step is
  bounded by ``|grad C| / (2 w)`` = 0.34 rad, below the 0.5 rad of a flip, so the 0.94 rad between the
  abduction limits is crossed in three frames or more.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from respilot.config.vector_matching import Recovery
from respilot.optim import SolveReport
from respilot.optim.report import Status

__all__ = ["BASIN_RAD", "NOMINAL_RATE_HZ", "BasinRecovery", "smoothstep", "usable"]

BASIN_RAD = 0.05
"""A fresh solution further than this from the tracked one (any joint) is in another basin."""
NOMINAL_RATE_HZ = 100.0
"""Input rate that bounds a blend's frame count when timestamps do not advance."""


def smoothstep(s: float) -> float:
    """``3 s^2 - 2 s^3`` on [0, 1] (zero slope at both ends), clamped outside."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def usable(report: SolveReport) -> bool:
    """A solve whose configuration and cost are finite and that was not held."""
    return report.status is not Status.HELD and bool(np.isfinite(report.value)) and bool(np.isfinite(report.x).all())


class BasinRecovery:
    """The state of one retargeter's recovery: when the next fresh solve is due, and the blend under way.

    Attributes:
        options: the settings.
        checks: fresh solves run (since construction).
        triggers: blends started (since construction), by a fresh solve or by :meth:`start` from outside.
        fresh_triggers: blends started because a fresh solve was clearly better.
    """

    def __init__(self, options: Recovery) -> None:
        self.options = options
        self.checks = 0
        self.triggers = 0
        self.fresh_triggers = 0
        self._max_frames = max(1, math.ceil(NOMINAL_RATE_HZ * options.blend_s - 1e-9))
        self.reset()

    def reset(self) -> None:
        """Forget the blend and check on the next frame."""
        self._since = self.options.every_frames - 1
        self._checked_cost = math.inf
        self._target: NDArray[np.float64] | None = None
        self._start_s = 0.0
        self._frames = 0

    @property
    def blending(self) -> bool:
        return self._target is not None

    @property
    def target_q(self) -> NDArray[np.float64]:
        """The fresh basin's solution being blended to (only while :attr:`blending`)."""
        assert self._target is not None
        return self._target

    def due(self, tracked_cost: float) -> bool:
        """Whether a fresh solve is due this frame (periodic, or the tracked cost rose by the margin)."""
        self._since += 1
        rose = tracked_cost > self._checked_cost * (1.0 + self.options.margin_rel)
        if self.blending or (self._since < self.options.every_frames and not rose):
            return False
        self._since, self._checked_cost = 0, tracked_cost
        self.checks += 1
        return True

    def consider(self, tracked: SolveReport, fresh: SolveReport, q_tracked: NDArray[np.float64], t_s: float) -> bool:
        """Start a blend to ``fresh`` when it is clearly better and in another basin; whether it started."""
        if not usable(fresh) or fresh.value >= tracked.value * (1.0 - self.options.margin_rel):
            return False
        if np.abs(fresh.x - q_tracked).max() <= BASIN_RAD:
            return False
        self.start(fresh.x, t_s)
        self.fresh_triggers += 1
        return True

    def start(self, q_target: NDArray[np.float64], t_s: float) -> None:
        """Start a blend to ``q_target`` from the frame at ``t_s`` (a fresh solve's, or the anchors')."""
        self._target, self._start_s, self._frames = q_target.copy(), float(t_s), 0
        self.triggers += 1

    def blend(
        self, q_tracked: NDArray[np.float64], q_target: NDArray[np.float64], t_s: float
    ) -> tuple[NDArray[np.float64], bool]:
        """This frame's output between the two warm-started solutions, and whether the blend is complete."""
        self._frames += 1
        elapsed = (t_s - self._start_s) / self.options.blend_s if np.isfinite(t_s) else 0.0
        progress = max(elapsed, self._frames / self._max_frames)
        if progress >= 1.0:
            self._target = None
            self._checked_cost = math.inf
            return q_target, True
        self._target = q_target.copy()
        return q_tracked + smoothstep(progress) * (q_target - q_tracked), False

    def abort(self) -> None:
        """Drop the blend (its target could not be solved, or the retargeter was restarted elsewhere)."""
        self._target = None
