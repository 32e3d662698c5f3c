"""Smooth changes of q_c: a constraint engaged or released, the end of a self-collision detour, without a step.

Where it sits: around the constraint projection of Algorithm 2 (:class:`respilot.pipeline.core.Pipeline`), before
the safety check and the filter. The projection's answer would jump when R_c changes and when its self-collision
stage stops holding two links apart (the detour ends). Two mechanisms, each over ``frames`` frames N:

- :class:`DistanceRamp` (engaging): a finger that enters R_c is held at the gap it has, then at a distance that
  goes linearly to d (1/N of the way each frame). Each frame's q_c is the projection's answer for that distance.
- :class:`CommandFade` (releasing, and the end of a detour): q_c moves from the last output's correction (q_c -
  q_d of the previous frame) to the new one, each frame covering 1/(frames left) of the way (linear: q_c = q_d +
  (1 - w) * old + w * new, w = 1/N ... 1); q_d is smooth, so q_c has no step beyond 1/N of what the projection
  needs. A faded configuration that brings links together is moved apart by ``clear`` (the projection's
  :meth:`~respilot.constraints.ConstraintProjector.keep_clear`) and the fade goes on from there. The fade out of a
  detour waits while it has to be moved apart (the operator's hand went through where the robot's fingers cannot:
  the command waits beside the obstacle, as a real finger would, until the straight way on is clear: the
  operator's hand came back); a fade after a release always ends on time.

The pinch intent uses both (:mod:`respilot.pipeline.intent`); a pipeline whose R_c comes from pedals and keys
alone fades only the end of a detour (a pedal press acts at once, as in the paper).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError

__all__ = ["CommandFade", "DistanceRamp"]


class CommandFade:
    """The cross-fade of q_c (see the module docstring) over ``frames`` frames (1: none)."""

    def __init__(self, frames: int = 4) -> None:
        if frames < 1:
            raise InvalidInputError(f"a fade needs at least 1 frame, got {frames}")
        self.frames = frames
        self.reset()

    def reset(self) -> None:
        """No fade in progress and no last output (the next frame passes through)."""
        self._last_offset: NDArray[np.float64] | None = None
        self._left = 0
        self._patient = self._detour = False

    @property
    def active(self) -> bool:
        """Whether a fade is in progress."""
        return self._left > 1

    def start(self) -> None:
        """Fade from the last output over the next ``frames`` frames (R_c changed; nothing to fade from on the
        first frame)."""
        self._left = self.frames if self._last_offset is not None else 0
        self._patient = False

    def apply(
        self,
        q_d: NDArray[np.float64],
        q_c: NDArray[np.float64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        clear: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
        detour: bool = False,
    ) -> NDArray[np.float64]:
        """This frame's q_c: ``q_c`` itself, or on the way to it from the last output.

        ``clear``: the configuration nearest a faded one that keeps the hand's links apart (the configuration
        itself when it is clear). ``detour``: whether the projection moved this frame's q_c apart; the frame after
        a detour ends starts a (patient) fade.
        """
        offset = q_c - q_d
        out = q_c
        if self._detour and not detour and self._left == 0 and self._last_offset is not None:
            self._left, self._patient = self.frames, True
        self._detour = detour
        if self._left > 1 and self._last_offset is not None:
            share = 1.0 / self._left
            out = np.clip(q_d + (1.0 - share) * self._last_offset + share * offset, lower, upper)
            moved = False
            if clear is not None:
                cleared = clear(out)
                moved, out = not np.array_equal(cleared, out), cleared
            if not (moved and self._patient):  # the end of a detour waits while its way on is blocked
                self._left -= 1
        else:
            self._left = 0
        self._last_offset = out - q_d
        return out


class DistanceRamp:
    """Each constrained finger's fingertip-to-thumb-tip distance to hold, brought to its target over ``frames``
    frames from where the fingertip is.

    The engagement half of the cross-fade: a finger that enters R_c is not pulled to d in one frame (a step in q_c,
    and in joint space the straight way there can cross another finger), its distance goes from the gap it has in
    the last command to d, 1/``frames`` of the way each frame (linear), and every frame's q_c is the projection's
    own answer for that distance: continuous, warm-started, kept clear by the self-collision stage. A finger whose
    target changes (it became the pinch the others joined, or joined one) moves from the distance it was held at.
    """

    def __init__(self, frames: int = 4) -> None:
        if frames < 1:
            raise InvalidInputError(f"a ramp needs at least 1 frame, got {frames}")
        self.frames = frames
        self._ramps: dict[str, tuple[float, float, int]] = {}  # finger -> (from, to, frames left)

    def reset(self) -> None:
        self._ramps = {}

    def distances_m(self, targets_m: Mapping[str, float], gap_m: Callable[[str], float]) -> dict[str, float]:
        """This frame's distance [m] for each finger of ``targets_m`` (its target); a finger new to the targets starts
        from ``gap_m(finger)`` (its gap in the last command, asked for only then)."""
        out: dict[str, float] = {}
        ramps: dict[str, tuple[float, float, int]] = {}
        for finger, target in targets_m.items():
            ramp = self._ramps.get(finger)
            if ramp is None:
                ramp = (gap_m(finger), target, self.frames)
            elif ramp[1] != target:
                ramp = (self._value(ramp), target, self.frames)  # from where it is held now
            start, _, left = ramp
            ramps[finger] = (start, target, max(left - 1, 0))
            out[finger] = self._value(ramps[finger])
        self._ramps = ramps
        return out

    def _value(self, ramp: tuple[float, float, int]) -> float:
        start, target, left = ramp
        return target + (start - target) * left / self.frames
