"""Smooth changes of q_c: a constraint engaged or released, the end of a self-collision detour, without a step.

Where it sits: around the constraint projection of Algorithm 2 (:class:`respilot.pipeline.core.Pipeline`), before
the safety check and the filter. The projection's answer would jump when R_c changes and when its self-collision
stage stops holding two links apart (the detour ends). Two mechanisms, each over ``blend_s`` seconds T (40 ms:
4 frames at 100 Hz), timed by the frames' timestamps so that a blend lasts as long at any input rate:

- :class:`DistanceRamp` (engaging): a finger that enters R_c is held at the gap it has, then at a distance that
  goes linearly to d (dt/T of the way in a frame dt after the last). Each frame's q_c is the projection's answer
  for that distance.
- :class:`CommandFade` (releasing, and the end of a detour): q_c moves from the last output's correction (q_c -
  q_d of the previous frame) to the new one, each frame covering its share of the time left (linear: q_c = q_d +
  (1 - w) * old + w * new, w = dt/T ... 1); q_d is smooth, so q_c has no step beyond dt/T of what the projection
  needs. A faded configuration that brings links together is moved apart by ``clear`` (the projection's
  :meth:`~respilot.constraints.ConstraintProjector.keep_clear`) and the fade goes on from there. The fade out of a
  detour waits while it has to be moved apart (the operator's hand went through where the robot's fingers cannot:
  the command waits beside the obstacle, as a real finger would, until the straight way on is clear: the
  operator's hand came back); a fade after a release always ends on time.

The pinch intent uses both (:mod:`respilot.pipeline.intent`); a pipeline whose R_c comes from pedals and keys
alone fades only the end of a detour (a pedal press acts at once, as in the paper).

A frame whose timestamp does not advance past the last one (a repeated frame, a clock that went back) counts as
one frame at :data:`NOMINAL_RATE_HZ`, so a blend always ends; a frame after a gap longer than T ends it at once.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError

__all__ = ["BLEND_S", "NOMINAL_RATE_HZ", "CommandFade", "DistanceRamp"]

BLEND_S = 0.04
"""How long an engagement ramp or a fade lasts [s] (4 frames at 100 Hz, 5 at a 120 Hz glove, 2 at a 30 Hz camera)."""
NOMINAL_RATE_HZ = 100.0
"""The frame rate a frame whose timestamp does not advance is counted at [Hz]."""
_DONE = 1e-6
"""A blend this close to its end [share of T] is complete (timestamps in floating point are not exact)."""


class _BlendClock:
    """The share of a blend's time T that each frame covers, from the frames' timestamps."""

    def __init__(self, blend_s: float, what: str) -> None:
        if not (np.isfinite(blend_s) and blend_s > 0):
            raise InvalidInputError(f"{what} needs a positive duration blend_s [s], got {blend_s}")
        self.blend_s = float(blend_s)
        self.reset()

    def reset(self) -> None:
        self._last_s: float | None = None

    def share(self, t_s: float) -> float:
        """The share of T [0-1] from the last frame to the frame at ``t_s`` (one nominal frame when time did not
        advance)."""
        last, self._last_s = self._last_s, float(t_s)
        if last is None or not (np.isfinite(t_s) and t_s > last):
            return min(1.0, 1.0 / (NOMINAL_RATE_HZ * self.blend_s))
        return min(1.0, (float(t_s) - last) / self.blend_s)


class CommandFade:
    """The cross-fade of q_c (see the module docstring) over ``blend_s`` seconds."""

    def __init__(self, blend_s: float = BLEND_S) -> None:
        self._clock = _BlendClock(blend_s, "a fade")
        self.reset()

    def reset(self) -> None:
        """No fade in progress and no last output (the next frame passes through)."""
        self._last_offset: NDArray[np.float64] | None = None
        self._left = 0.0  # the share of blend_s still to go
        self._patient = self._detour = False
        self._clock.reset()

    @property
    def active(self) -> bool:
        """Whether a fade is in progress."""
        return self._left > _DONE

    def start(self) -> None:
        """Fade from the last output over the next ``blend_s`` (R_c changed; nothing to fade from on the first
        frame)."""
        self._left = 1.0 if self._last_offset is not None else 0.0
        self._patient = False

    def apply(
        self,
        q_d: NDArray[np.float64],
        q_c: NDArray[np.float64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        clear: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
        detour: bool = False,
        t_s: float = float("nan"),
    ) -> NDArray[np.float64]:
        """This frame's q_c: ``q_c`` itself, or on the way to it from the last output.

        ``clear``: the configuration nearest a faded one that keeps the hand's links apart (the configuration
        itself when it is clear). ``detour``: whether the projection moved this frame's q_c apart; the frame after
        a detour ends starts a (patient) fade. ``t_s``: the frame's timestamp [s] (not finite: one nominal frame).
        """
        step = self._clock.share(t_s)
        offset = q_c - q_d
        out = q_c
        if self._detour and not detour and self._left == 0.0 and self._last_offset is not None:
            self._left, self._patient = 1.0, True
        self._detour = detour
        if self._left > step + _DONE and self._last_offset is not None:
            share = step / self._left
            out = np.clip(q_d + (1.0 - share) * self._last_offset + share * offset, lower, upper)
            moved = False
            if clear is not None:
                cleared = clear(out)
                moved, out = not np.array_equal(cleared, out), cleared
            if not (moved and self._patient):  # the end of a detour waits while its way on is blocked
                self._left -= step
        else:
            self._left = 0.0
        self._last_offset = out - q_d
        return out


class DistanceRamp:
    """Each constrained finger's fingertip-to-thumb-tip distance to hold, brought to its target over ``blend_s``
    seconds from where the fingertip is.

    The engagement half of the cross-fade: a finger that enters R_c is not pulled to d in one frame (a step in q_c,
    and in joint space the straight way there can cross another finger), its distance goes from the gap it has in
    the last command to d, linearly in time (dt/``blend_s`` of the way in a frame dt after the last), and every
    frame's q_c is the projection's own answer for that distance: continuous, warm-started, kept clear by the
    self-collision stage. A finger whose target changes (it became the pinch the others joined, or joined one)
    moves from the distance it was held at.
    """

    def __init__(self, blend_s: float = BLEND_S) -> None:
        self._clock = _BlendClock(blend_s, "a ramp")
        self._ramps: dict[str, tuple[float, float, float]] = {}  # finger -> (from, to, share of the way done)

    def reset(self) -> None:
        self._ramps = {}
        self._clock.reset()

    def distances_m(
        self, targets_m: Mapping[str, float], gap_m: Callable[[str], float], t_s: float = float("nan")
    ) -> dict[str, float]:
        """This frame's distance [m] for each finger of ``targets_m`` (its target); a finger new to the targets starts
        from ``gap_m(finger)`` (its gap in the last command, asked for only then). ``t_s``: the frame's timestamp [s]
        (not finite: one nominal frame)."""
        step = self._clock.share(t_s)
        out: dict[str, float] = {}
        ramps: dict[str, tuple[float, float, float]] = {}
        for finger, target in targets_m.items():
            ramp = self._ramps.get(finger)
            if ramp is None:
                ramp = (gap_m(finger), target, 0.0)
            elif ramp[1] != target:
                ramp = (self._value(ramp), target, 0.0)  # from where it is held now
            start, _, done = ramp
            done = done + step
            ramps[finger] = (start, target, 1.0 if done >= 1.0 - _DONE else done)
            out[finger] = self._value(ramps[finger])
        self._ramps = ramps
        return out

    @staticmethod
    def _value(ramp: tuple[float, float, float]) -> float:
        start, target, done = ramp
        return target + (start - target) * (1.0 - done)
