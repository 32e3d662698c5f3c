"""Scripted operators: a task played by the synthetic operator's hand, as glove keyframes and pedal presses.

A script is what an operator does, written down: a sequence of hand poses with the time each is reached
(:class:`Keyframe`), held or moved between with minimum-jerk timing (how people move between postures),
and the times the operator taps a pedal (:class:`PedalPress`, toggling a finger's fingertip constraint).
Poses are nominal human configurations, glove channels in degrees, usually a calibration pose with a few
channels changed (:func:`pose`), and the operator plays them in their own way
(:meth:`~respilot.calibration.operator.SyntheticOperator.personal`: their range of motion and offsets).

:class:`ScriptedOperatorSource` is a :class:`~respilot.pipeline.loop.FrameSource`: at control time
``now_s`` it gives the newest frame of a glove sampling at ``rate_hz``, with glove angles and the
operator's keypoints (from the human hand model), so every retargeter can take it.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary, load_pose_library
from respilot.errors import InvalidInputError, UnknownNameError
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD, N_GLOVE_ANGLES
from respilot.io.toggles import ToggleEvent

__all__ = ["Keyframe", "OperatorScript", "PedalPress", "ScriptedOperatorSource", "blend", "pose", "shifted", "with_channels"]

_CHANNEL = {name: i for i, name in enumerate(GLOVE_CHANNELS)}


@functools.cache
def _default_library() -> PoseLibrary:
    return load_pose_library()


def pose(base: str | None = None, **channels_deg: float) -> NDArray[np.float64]:
    """A nominal hand pose [rad, glove order]: calibration pose ``base`` of the Allegro's library (or an open hand)
    with channels set in degrees.

    Example: ``pose("pinch_index_far", thumb_cmc_flex=30.0)``.
    """
    angles = np.zeros(N_GLOVE_ANGLES)
    if base is not None:
        angles = np.array(_default_library().pose(base).human_angles_rad, dtype=np.float64)
    return with_channels(angles, channels_deg)


def with_channels(angles_rad: NDArray[np.float64], channels_deg: dict[str, float]) -> NDArray[np.float64]:
    """``angles_rad`` (glove order) with some channels set to ``channels_deg`` [deg], within the human range."""
    out = np.array(angles_rad, dtype=np.float64)
    for name, value in channels_deg.items():
        out[_channel(name)] = np.deg2rad(value)
    return np.clip(out, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])


def shifted(angles_rad: NDArray[np.float64], delta_deg: dict[str, float]) -> NDArray[np.float64]:
    """``angles_rad`` (glove order) with some channels changed by ``delta_deg`` [deg], within the human range."""
    out = np.array(angles_rad, dtype=np.float64)
    for name, value in delta_deg.items():
        out[_channel(name)] += np.deg2rad(value)
    return np.clip(out, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])


def _channel(name: str) -> int:
    if name not in _CHANNEL:
        raise UnknownNameError("glove channel", name, GLOVE_CHANNELS)
    return _CHANNEL[name]


def blend(a: NDArray[np.float64], b: NDArray[np.float64], weight_b: float) -> NDArray[np.float64]:
    """The pose ``weight_b`` of the way from ``a`` to ``b``."""
    return (1.0 - weight_b) * np.asarray(a) + weight_b * np.asarray(b)


@dataclass(frozen=True)
class Keyframe:
    """The hand reaches ``angles_rad`` (nominal, glove order) at ``time_s`` and moves on from there."""

    time_s: float
    angles_rad: NDArray[np.float64]
    label: str = ""


@dataclass(frozen=True)
class PedalPress:
    """The operator taps the pedal of ``finger`` at ``time_s`` (its constraint toggles)."""

    time_s: float
    finger: str


@dataclass(frozen=True)
class OperatorScript:
    """A task as an operator plays it.

    Attributes:
        keyframes: poses with the time they are reached, in time order (hold a pose by repeating it).
        pedal: pedal presses (the constraints the script uses); ``without_pedal()`` drops them.
        duration_s: how long the run lasts (at least the last keyframe).
        notes: how the script was made (shown in the docs).
    """

    keyframes: tuple[Keyframe, ...]
    pedal: tuple[PedalPress, ...] = ()
    duration_s: float = 0.0
    notes: str = ""
    _times: NDArray[np.float64] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.keyframes:
            raise InvalidInputError("an operator script needs at least one keyframe")
        times = np.array([k.time_s for k in self.keyframes])
        if times[0] < 0 or np.any(np.diff(times) < 0):
            raise InvalidInputError(f"keyframe times must start at >= 0 s and not decrease, got {times.tolist()}")
        for k in self.keyframes:
            if np.asarray(k.angles_rad).shape != (N_GLOVE_ANGLES,):
                raise InvalidInputError(f"keyframe at {k.time_s} s ({k.label}): angles must have shape ({N_GLOVE_ANGLES},)")
        duration = max(self.duration_s, float(times[-1]))
        for press in self.pedal:
            if not 0 <= press.time_s <= duration:
                raise InvalidInputError(f"pedal press at {press.time_s} s is outside the script (0-{duration} s)")
        object.__setattr__(self, "duration_s", duration)
        object.__setattr__(self, "_times", times)

    def nominal_angles(self, time_s: float) -> NDArray[np.float64]:
        """The nominal pose at ``time_s``: minimum-jerk between the keyframes around it, held after the last."""
        times = self._times
        if time_s <= times[0]:
            return np.asarray(self.keyframes[0].angles_rad, dtype=np.float64)
        if time_s >= times[-1]:
            return np.asarray(self.keyframes[-1].angles_rad, dtype=np.float64)
        k = int(np.searchsorted(times, time_s, side="right")) - 1
        span = times[k + 1] - times[k]
        s = (time_s - times[k]) / span if span > 0 else 1.0
        w = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
        return blend(self.keyframes[k].angles_rad, self.keyframes[k + 1].angles_rad, w)

    def without_pedal(self) -> OperatorScript:
        return OperatorScript(self.keyframes, (), self.duration_s, self.notes)

    def toggle_events(self) -> list[ToggleEvent]:
        return [ToggleEvent(p.time_s, p.finger, "pedal") for p in self.pedal]

    def fingers_used(self) -> tuple[str, ...]:
        return tuple(sorted({p.finger for p in self.pedal}))

    @staticmethod
    def build(
        steps: Sequence[tuple[float, NDArray[np.float64], str]],
        pedal: Sequence[tuple[float, str]] = (),
        *,
        notes: str = "",
        tail_s: float = 1.0,
    ) -> OperatorScript:
        """A script from ``(duration to reach [s], pose, label)`` steps: each step's pose is reached that long
        after the previous one (0 for the first), and the run ends ``tail_s`` after the last."""
        keyframes, t = [], 0.0
        for duration, angles, label in steps:
            t += float(duration)
            keyframes.append(Keyframe(t, np.asarray(angles, dtype=np.float64), label))
        presses = tuple(PedalPress(float(time_s), finger) for time_s, finger in pedal)
        return OperatorScript(tuple(keyframes), presses, t + tail_s, notes)


class ScriptedOperatorSource:
    """The operator playing a script, sampled by a glove at ``rate_hz`` (a frame source for the loop)."""

    def __init__(self, script: OperatorScript, operator: SyntheticOperator | None = None, *, rate_hz: float = 120.0) -> None:
        self.script = script
        self.operator = operator if operator is not None else SyntheticOperator()
        self.rate_hz = rate_hz
        self._index = -1
        self._frame: HandFrame | None = None
        # the whole script's samples at once (the hand model is vectorised): frames are then cheap to hand out
        n = int(np.floor(script.duration_s * rate_hz + 1e-9)) + 1
        self._angles = np.stack([self.angles_at(k / rate_hz) for k in range(n)])
        self._keypoints = self.operator.hand.keypoints(self._angles)

    def angles_at(self, time_s: float) -> NDArray[np.float64]:
        """The glove angles the operator's hand has at ``time_s`` (their personal version of the script)."""
        return self.operator.personal(self.script.nominal_angles(time_s))

    def frame_at(self, time_s: float) -> HandFrame:
        angles = self.angles_at(time_s)
        return HandFrame(time_s, angles, self.operator.hand.keypoints(angles))

    def poll(self, now_s: float) -> HandFrame | None:
        index = int(np.floor(now_s * self.rate_hz + 1e-9))
        if index < 0:
            return None
        if index != self._index:
            self._index = index
            if index < len(self._angles):
                self._frame = HandFrame(index / self.rate_hz, self._angles[index], self._keypoints[index])
            else:  # after the script: the operator holds the last pose
                self._frame = self.frame_at(index / self.rate_hz)
        return self._frame
