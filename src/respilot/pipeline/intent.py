"""Pinch intent: the fingertip constraints engaged from the operator's own hand, beside the pedals and keys.

Where it sits: the first stage of Algorithm 2 (:class:`respilot.pipeline.core.Pipeline` with ``intent=``).
Per frame it reads the human thumb-to-fingertip distances (the frame's keypoints, or the human model of
its glove angles), folds in the explicit toggle events of that frame and returns R_c with a reason per
finger; after the projection, :meth:`PinchIntent.blend` cross-fades q_c between the old and the new R_c.

Per finger (index, middle, ring) a small state machine:

- ``free`` -> ``intent`` when the tip gap is below the finger's close threshold, the gap is closing or
  still (its rate at most ``still_m_s``; unknown on the first frame, so never engaged there) and the
  finger's shape is a tip pinch (the thumb tip is nearer the
  finger's tip than its PIP joint: not a key pinch on the side of the finger's middle phalanx, nor a fist).
- ``intent`` -> ``free`` when the gap opens past the open threshold (hysteresis: no chatter in between).
- At most ``max_intent`` fingers (default 1) are engaged by intent, the nearest candidates first; a finger
  that meets the conditions replaces an engaged one whose gap is back above its close threshold or larger
  than its own by more than half its band (the thumb moved from one finger to the other).
- An explicit toggle always wins: pressed while engaged (by intent or a press) -> ``held_open``, which keeps
  the constraint off until the hand opens past the open threshold (then ``free``) or the next press;
  pressed while not engaged -> ``pedal``, engaged until the next press whatever the hand does.

Thresholds (per operator, :meth:`PinchIntent.from_samples` on a calibration's samples): ``loosest`` is the largest tip gap the
operator held in that finger's calibration pinch poses (what the operator calls touching), and ``width`` the
operator's finger width, the median spacing of neighbouring MCP knuckles in the calibration keypoints.
close = loosest + width / 2 (within half a finger's width of the loosest pinch), open = loosest + width (a
whole finger's width apart). Without a calibration, the same rule on the default human model's knuckles and
a loosest pinch of :data:`DEFAULT_LOOSEST_M` (20 mm: keypoints of touching pads sit about that far apart).

Smoothness: when R_c changes, q_c moves from the old correction (q_c - q_d of the previous frame) to the
new one over ``blend_frames`` frames N, each frame covering 1/(frames left) of the way (linear: q_c = q_d +
(1 - w) * old + w * new, w = 1/N ... 1); q_d is smooth, so q_c has no step beyond 1/N of what the projection
needs. With the projection's self-collision stage a faded configuration that brings links together is moved
apart, and the fade goes on from there (the detour fades out too); so does the end of a detour the
projection itself made.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError, UnknownNameError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.io.toggle_events import DEFAULT_FINGERS, ToggleEvent

__all__ = ["DEFAULT_LOOSEST_M", "DETOUR_PATIENCE", "FingerThresholds", "PinchIntent", "finger_width_m", "tip_gaps_m"]

THUMB_TIP = 4
TIPS = {"index": 8, "middle": 12, "ring": 16}
PIPS = {"index": 6, "middle": 10, "ring": 14}
KNUCKLES = (5, 9, 13, 17)
DEFAULT_LOOSEST_M = 0.020
DETOUR_PATIENCE = 4
"""The fade out of the projection's detour does not count down in a frame it had to be moved apart (the
operator's hand went through where the robot's fingers cannot: the command waits beside the obstacle), for at
most this many times ``blend_frames`` frames; a fade after a change of R_c always ends on time."""
STILL_M_S = 0.05
"""Gap rates up to this [m/s] count as still (tracking noise and tremor); faster is opening."""


@dataclass(frozen=True)
class FingerThresholds:
    """One finger's hysteresis band [m]: engage below ``close_m``, release above ``open_m``."""

    close_m: float
    open_m: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.close_m) and np.isfinite(self.open_m) and 0 < self.close_m < self.open_m):
            raise InvalidInputError(f"pinch thresholds need 0 < close < open, got close {self.close_m} m, open {self.open_m} m")


def tip_gaps_m(keypoints_m: NDArray[np.float64]) -> dict[str, float]:
    """Thumb tip to index, middle and ring tip distances of (21, 3) human keypoints [m]."""
    return {f: float(np.linalg.norm(keypoints_m[i] - keypoints_m[THUMB_TIP])) for f, i in TIPS.items()}


def finger_width_m(keypoints_m: Sequence[NDArray[np.float64]]) -> float:
    """The median spacing of neighbouring MCP knuckles over some (21, 3) keypoint sets: a finger's width [m]."""
    spacings = [np.linalg.norm(k[a] - k[b]) for k in keypoints_m for a, b in itertools.pairwise(KNUCKLES)]
    if not spacings:
        raise InvalidInputError("a finger width needs at least one keypoint set")
    return float(np.median(spacings))


def _band(loosest_m: float, width_m: float) -> FingerThresholds:
    return FingerThresholds(close_m=loosest_m + 0.5 * width_m, open_m=loosest_m + width_m)


@dataclass
class _Finger:
    state: str = "free"  # free | intent | pedal | held_open
    gap_m: float = float("inf")
    time_s: float | None = None


@dataclass
class PinchIntent:
    """Pinch intent for the pipeline (see the module docstring).

    Args:
        thresholds: each finger's band (fingers without one are never engaged by intent, only by presses).
        human: the human model for frames that carry only glove angles.
        still_m_s: gap rates up to this count as still.
        blend_frames: frames over which q_c cross-fades when R_c changes (1: no blend).
        max_intent: the most fingers intent engages at once (presses add more). 1: a robot fingertip held 1 cm
            from the thumb's leaves no room for another (on the Allegro hand two tips 1 cm from the thumb's
            are at most 2 cm apart, their 12 mm spheres need 2.4 cm, and the fingers' links collide).
    """

    thresholds: dict[str, FingerThresholds]
    human: HumanHand = field(default_factory=HumanHand)
    still_m_s: float = STILL_M_S
    blend_frames: int = 4
    max_intent: int = 1
    _fingers: dict[str, _Finger] = field(init=False, repr=False)
    _active: frozenset[str] = field(init=False, repr=False, default=frozenset())
    _last_offset: NDArray[np.float64] | None = field(init=False, repr=False, default=None)
    _fade_left: int = field(init=False, repr=False, default=0)
    _fade_used: int = field(init=False, repr=False, default=0)
    _patient: bool = field(init=False, repr=False, default=False)
    _detour: bool = field(init=False, repr=False, default=False)

    def __post_init__(self) -> None:
        unknown = [f for f in self.thresholds if f not in TIPS]
        if unknown:
            raise UnknownNameError("pinch finger", unknown[0], tuple(TIPS))
        if not (np.isfinite(self.still_m_s) and self.still_m_s >= 0):
            raise InvalidInputError(f"still_m_s must be a non-negative speed, got {self.still_m_s}")
        if self.blend_frames < 1:
            raise InvalidInputError(f"blend_frames must be at least 1, got {self.blend_frames}")
        if self.max_intent < 1:
            raise InvalidInputError(f"max_intent must be at least 1, got {self.max_intent}")
        self.reset()

    # ---------------------------------------------------------------------------------- building
    @classmethod
    def default(cls, human: HumanHand | None = None, **options: object) -> PinchIntent:
        """The documented default band: a 20 mm loosest pinch and the human model's knuckle spacing."""
        human = human if human is not None else HumanHand()
        width = finger_width_m([human.keypoints(np.zeros(20))])
        return cls({f: _band(DEFAULT_LOOSEST_M, width) for f in DEFAULT_FINGERS}, human, **options)  # type: ignore[arg-type]

    @classmethod
    def from_samples(cls, samples: Sequence[Any], human: HumanHand | None = None, **options: object) -> PinchIntent:
        """Per-operator bands from calibration samples (poses ``pinch_<finger>_*``): close = the loosest measured
        pinch + half a finger width, open = loosest + a finger width (glove-only samples: ``human``'s keypoints).
        A sample is anything with ``pose_id``, ``glove_angles_rad`` and ``keypoints_palm_m`` (a calibration's
        samples; :func:`respilot.factory.intent_for` builds the intent of a calibration).

        Raises:
            InvalidInputError: no samples.
        """
        human = human if human is not None else HumanHand()
        keypoints, loosest = [], dict.fromkeys(TIPS, 0.0)
        found: set[str] = set()
        for sample in samples:
            points = sample.keypoints_palm_m if sample.keypoints_palm_m is not None else human.keypoints(sample.glove_angles_rad)
            keypoints.append(points)
            for finger in TIPS:
                if sample.pose_id.startswith(f"pinch_{finger}"):
                    loosest[finger] = max(loosest[finger], tip_gaps_m(points)[finger])
                    found.add(finger)
        width = finger_width_m(keypoints)
        bands = {f: _band(loosest[f] if f in found else DEFAULT_LOOSEST_M, width) for f in TIPS}
        return cls(bands, human, **options)  # type: ignore[arg-type]

    # ---------------------------------------------------------------------------------- running
    def reset(self) -> None:
        """Everything free, no blend in progress."""
        self._fingers = {f: _Finger() for f in TIPS}
        self._active = frozenset()
        self._last_offset = None
        self._fade_left = self._fade_used = 0
        self._patient = self._detour = False

    @property
    def active(self) -> frozenset[str]:
        """R_c after the last frame."""
        return self._active

    def states(self) -> dict[str, str]:
        """Each finger's state (``free``, ``intent``, ``pedal``, ``held_open``)."""
        return {f: s.state for f, s in self._fingers.items()}

    def gaps_m(self) -> dict[str, float]:
        """Each finger's thumb-to-fingertip distance in the last frame [m] (fingers not measured yet left out)."""
        return {f: s.gap_m for f, s in self._fingers.items() if s.time_s is not None}

    def update(self, frame: HandFrame, events: Iterable[ToggleEvent] = ()) -> tuple[frozenset[str], str]:
        """R_c after ``frame`` and this frame's explicit ``events``, and the reason (``index: intent 12 mm``, ...)."""
        gaps, shape = self._measure(frame)
        for event in events:
            finger = self._fingers.get(event.finger)
            if finger is None:
                raise UnknownNameError("finger", event.finger, tuple(TIPS))
            finger.state = "held_open" if finger.state in ("intent", "pedal") else "pedal"
        candidates = []
        for name, finger in self._fingers.items():
            gap = gaps[name]
            rate = float("inf")  # unknown on a finger's first frame: neither closing nor still
            if finger.time_s is not None and frame.timestamp_s > finger.time_s and np.isfinite(finger.gap_m):
                rate = (gap - finger.gap_m) / (frame.timestamp_s - finger.time_s)
            elif finger.time_s is not None and frame.timestamp_s <= finger.time_s:
                rate = 0.0  # the same instant again (a repeated frame): still
            finger.gap_m, finger.time_s = gap, frame.timestamp_s
            band = self.thresholds.get(name)
            if band is None:
                continue
            if finger.state == "intent" and gap > band.open_m:
                finger.state = "free"
            elif finger.state == "held_open" and gap > band.open_m:
                finger.state = "free"
            elif finger.state == "free" and gap < band.close_m and rate <= self.still_m_s and shape[name]:
                candidates.append(name)
        self._engage(sorted(candidates, key=gaps.__getitem__), gaps)
        active = frozenset(f for f, s in self._fingers.items() if s.state in ("intent", "pedal"))
        if active != self._active:
            self._fade_left = self.blend_frames if self._last_offset is not None else 0
            self._fade_used, self._patient = 0, False
        self._active = active
        reason = ", ".join(
            f"{f}: {s.state} {1e3 * gaps[f]:.0f} mm" for f, s in self._fingers.items() if s.state != "free" or f in active
        )
        return active, reason

    def blend(
        self,
        q_d: NDArray[np.float64],
        q_c: NDArray[np.float64],
        lower: NDArray[np.float64],
        upper: NDArray[np.float64],
        clear: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
        detour: bool = False,
    ) -> NDArray[np.float64]:
        """q_c cross-faded from the last output's correction to this one after a change of R_c: each frame covers
        1 / (frames left) of the way, so over ``blend_frames`` frames the fade is linear and the last frame is q_c.

        ``clear``: the configuration nearest a cross-faded one that keeps the hand's links apart (the projection's
        self-collision stage, :meth:`respilot.constraints.ConstraintProjector.keep_clear`; the configuration
        itself when it is clear). The next frame fades on from there, so a detour is faded out over the frames
        left instead of ending in a step (the fade out of the projection's own detour waits while it has to be
        moved apart: :data:`DETOUR_PATIENCE`).
        ``detour``: whether the projection moved this frame's q_c apart; the frame after a detour ends starts a
        fade as a change of R_c does (the configuration it held the links apart in is left smoothly).
        """
        offset = q_c - q_d
        out = q_c
        if self._detour and not detour and self._fade_left == 0 and self._last_offset is not None:
            self._fade_left, self._fade_used, self._patient = self.blend_frames, 0, True
        self._detour = detour
        if self._fade_left > 1 and self._last_offset is not None:
            share = 1.0 / self._fade_left
            out = np.clip(q_d + (1.0 - share) * self._last_offset + share * offset, lower, upper)
            moved = False
            if clear is not None:
                cleared = clear(out)
                moved, out = not np.array_equal(cleared, out), cleared
            self._fade_used += 1
            if not (moved and self._patient and self._fade_used < DETOUR_PATIENCE * self.blend_frames):
                self._fade_left -= 1
        else:
            self._fade_left = 0
        self._last_offset = out - q_d
        return out

    def _engage(self, candidates: list[str], gaps: dict[str, float]) -> None:
        """Engage the candidates nearest first, at most ``max_intent`` fingers by intent. A candidate takes the
        place of the farthest intent finger when that one no longer meets its own close threshold, or is
        farther from the thumb than the candidate by more than half the candidate's hysteresis band (the
        operator moved the thumb from one finger to another without opening the hand; the half band keeps
        two fingers about as near from trading places back and forth)."""
        for name in candidates:
            engaged = [f for f, s in self._fingers.items() if s.state == "intent"]
            if len(engaged) >= self.max_intent:
                farthest = max(engaged, key=gaps.__getitem__)
                band = self.thresholds[name]
                loose = gaps[farthest] >= self.thresholds[farthest].close_m
                if not (loose or gaps[name] + 0.5 * (band.open_m - band.close_m) < gaps[farthest]):
                    return
                self._fingers[farthest].state = "free"
            self._fingers[name].state = "intent"

    def _measure(self, frame: HandFrame) -> tuple[dict[str, float], dict[str, bool]]:
        points = frame.keypoints_palm_m
        if points is None:
            if frame.glove_angles_rad is None:
                raise InvalidInputError(f"frame t={frame.timestamp_s:.3f} s has no keypoints nor glove angles (pinch intent)")
            points = self.human.keypoints(frame.glove_angles_rad)
        points = np.asarray(points, dtype=np.float64)
        if points.shape != (21, 3) or not np.isfinite(points).all():
            raise InvalidInputError(
                f"frame t={frame.timestamp_s:.3f} s: pinch intent needs finite (21, 3) keypoints, got {points.shape}"
            )
        gaps = tip_gaps_m(points)
        shape = {f: gaps[f] <= float(np.linalg.norm(points[PIPS[f]] - points[THUMB_TIP])) for f in TIPS}
        return gaps, shape
