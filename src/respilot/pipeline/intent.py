"""Pinch intent: the fingertip constraints engaged from the operator's own hand, beside the pedals and keys.

Where it sits: the first stage of Algorithm 2 (:class:`respilot.pipeline.core.Pipeline` with ``intent=``).
Per frame it reads the human thumb-to-fingertip distances (the frame's keypoints, or the human model of
its glove angles), folds in the explicit toggle events of that frame and returns R_c with a reason per
finger; after the projection the pipeline applies :attr:`PinchIntent.fade` (q_c cross-faded after a release).

Per finger (index, middle, ring) a small state machine:

- ``free`` -> ``intent`` when the tip gap is below the finger's close threshold, the gap is closing or
  still (its rate at most ``still_m_s``; unknown on the first frame, so never engaged there) and the
  finger's shape is a tip pinch (the thumb tip is nearer the
  finger's tip than its PIP joint: not a key pinch on the side of the finger's middle phalanx, nor a fist).
- ``intent`` -> ``free`` when the gap opens past the open threshold (hysteresis: no chatter in between).
- Several fingers may be engaged at once (a tripod or quadpod grasp as well as a pinch), nearest first. The
  first engaged finger is the pinch, held at the projection's d; a finger that joins it is held where its
  fingertip sphere touches the thumb's (:meth:`PinchIntent.hold_distances_m`, with the projection's
  self-collision stage: two fingertips 1 cm from the thumb's have no room beside each other). With
  ``max_intent`` below the number of fingers, a finger that meets the conditions replaces an engaged one whose
  gap is back above its close threshold or larger than its own by more than half its band (the thumb moved
  from one finger to the other).
- An explicit toggle always wins: pressed while engaged (by intent or a press) -> ``held_open``, which keeps
  the constraint off until the hand opens past the open threshold (then ``free``) or the next press;
  pressed while not engaged -> ``pedal``, engaged until the next press whatever the hand does.

Thresholds (per operator, :meth:`PinchIntent.from_samples` on a calibration's samples): ``loosest`` is the largest tip gap the
operator held in that finger's calibration pinch poses (what the operator calls touching), and ``width`` the
operator's finger width, the median spacing of neighbouring MCP knuckles in the calibration keypoints.
close = loosest + width / 2 (within half a finger's width of the loosest pinch), open = loosest + width (a
whole finger's width apart). Without a calibration, the same rule on the default human model's knuckles and
a loosest pinch of :data:`DEFAULT_LOOSEST_M` (20 mm: keypoints of touching pads sit about that far apart).

Smoothness (:mod:`respilot.pipeline.fade`, over ``blend_s``, 40 ms, timed by the frames' timestamps so that it is
the same at any input rate): an engaged finger's distance goes from
the gap its robot fingertip has to d (:meth:`PinchIntent.hold_distances_m`), each frame's q_c the projection's
answer; a release, and the end of a detour of the projection's self-collision stage, cross-fade q_c from the last
output (:attr:`PinchIntent.fade`).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError, UnknownNameError
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.io.toggle_events import DEFAULT_FINGERS, ToggleEvent
from respilot.pipeline.fade import BLEND_S, CommandFade, DistanceRamp

__all__ = ["DEFAULT_LOOSEST_M", "FingerThresholds", "PinchIntent", "finger_width_m", "tip_gaps_m"]

THUMB_TIP = 4
TIPS = {"index": 8, "middle": 12, "ring": 16}
PIPS = {"index": 6, "middle": 10, "ring": 14}
KNUCKLES = (5, 9, 13, 17)
DEFAULT_LOOSEST_M = 0.020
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
        blend_s: how long [s] an engaging finger's distance takes to ramp to d, and q_c to fade after a release
            (timed by the frames' timestamps).
        max_intent: the most fingers intent engages at once (presses add more); default 1, the nearest. The
            fingers that join the first are held at the grasp distance (:meth:`hold_distances_m`).
    """

    thresholds: dict[str, FingerThresholds]
    human: HumanHand = field(default_factory=HumanHand)
    still_m_s: float = STILL_M_S
    blend_s: float = BLEND_S
    max_intent: int = 1
    _fingers: dict[str, _Finger] = field(init=False, repr=False)
    _order: list[str] = field(init=False, repr=False, default_factory=list)
    _active: frozenset[str] = field(init=False, repr=False, default=frozenset())
    fade: CommandFade = field(init=False, repr=False)
    """The cross-fade of q_c after a release or the end of a detour (the pipeline applies it after the projection)."""
    _ramp: DistanceRamp = field(init=False, repr=False)

    def __post_init__(self) -> None:
        unknown = [f for f in self.thresholds if f not in TIPS]
        if unknown:
            raise UnknownNameError("pinch finger", unknown[0], tuple(TIPS))
        if not (np.isfinite(self.still_m_s) and self.still_m_s >= 0):
            raise InvalidInputError(f"still_m_s must be a non-negative speed, got {self.still_m_s}")
        if self.max_intent < 1:
            raise InvalidInputError(f"max_intent must be at least 1, got {self.max_intent}")
        self.fade = CommandFade(self.blend_s)
        self._ramp = DistanceRamp(self.blend_s)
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
        self._order = []
        self.fade.reset()
        self._ramp.reset()

    @property
    def active(self) -> frozenset[str]:
        """R_c after the last frame."""
        return self._active

    def states(self) -> dict[str, str]:
        """Each finger's state (``free``, ``intent``, ``pedal``, ``held_open``)."""
        return {f: s.state for f, s in self._fingers.items()}

    def engaged_order(self) -> tuple[str, ...]:
        """R_c in the order its fingers were engaged (the first is the pinch the others joined)."""
        return tuple(self._order)

    def hold_distances_m(
        self, d_m: float, grasp_m: Mapping[str, float], gap_m: Callable[[str], float], t_s: float = float("nan")
    ) -> dict[str, float]:
        """This frame's distance [m] to hold each finger of R_c at. The first engaged finger pinches at ``d_m``;
        fingers that join it are held at their ``grasp_m`` distance (the projection's
        :attr:`~respilot.constraints.ConstraintProjector.grasp_distances_m`, where the fingertip sphere touches the
        thumb's: they close round the thumb beside it, touching, as fingertips round an object between them do; d
        when not given). A newly engaged finger starts at ``gap_m(finger)`` (its robot fingertip's distance from the
        thumb tip in the last command) and gets there over ``blend_s`` (:class:`DistanceRamp`, timed by ``t_s``,
        the frame's timestamp [s]; not finite: one nominal frame)."""
        targets = {f: (d_m if k == 0 else grasp_m.get(f, d_m)) for k, f in enumerate(self._order)}
        return self._ramp.distances_m(targets, gap_m, t_s)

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
        joined = sorted(active - set(self._order), key=gaps.__getitem__)  # engaged in the same frame: nearest first
        self._order = [f for f in self._order if f in active] + joined
        if self._active - active:  # a release: the joint-space fade (an engagement ramps its distance instead)
            self.fade.start()
        self._active = active
        reason = ", ".join(
            f"{f}: {s.state} {1e3 * gaps[f]:.0f} mm" for f, s in self._fingers.items() if s.state != "free" or f in active
        )
        return active, reason

    def _engage(self, candidates: list[str], gaps: dict[str, float]) -> None:
        """Engage the candidates nearest first. The first engages; a candidate joins the intent fingers when it is
        about as near the thumb as the nearest of them, within half its hysteresis band (fingertips closing round
        one object together; a finger hovering beside a pinch is farther), while fewer than ``max_intent`` are
        engaged. Otherwise it takes the place of the farthest intent finger when that one no longer meets its own
        close threshold, or is farther from the thumb than the candidate by more than half the candidate's band
        (the operator moved the thumb from one finger to another without opening the hand; the half band keeps
        two fingers about as near from trading places back and forth)."""
        for name in candidates:
            engaged = [f for f, s in self._fingers.items() if s.state == "intent"]
            band = self.thresholds[name]
            half_m = 0.5 * (band.open_m - band.close_m)
            if engaged:
                joins = len(engaged) < self.max_intent and gaps[name] <= min(gaps[f] for f in engaged) + half_m
                if not joins:
                    farthest = max(engaged, key=gaps.__getitem__)
                    loose = gaps[farthest] >= self.thresholds[farthest].close_m
                    if not (loose or gaps[name] + half_m < gaps[farthest]):
                        continue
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
