"""Guided calibration: the operator is prompted through the library's poses and each hold is taken live.

Where this sits: between a live frame source (a glove or tracker, usually over Zenoh) and the fit
(:func:`respilot.calibration.fit.calibrate`). :class:`GuidedCalibration` is a state machine fed with frames
(``feed``: the frame's own source time, glove angles and/or keypoints) and operator commands (``command``:
``redo``, ``skip``, ``quit``); every change comes back as :class:`GuidedEvent` s for the prompters
(:mod:`respilot.calibration.prompt`) and the status link (:mod:`respilot.calibration.guided_link`).

For each pose: prompt (``pose``) -> wait until the hand has moved and come to rest
(:class:`~respilot.calibration.hold.RestDetector`) -> collect one second (``holding``) -> keep it if steady
(``accepted``; the mean of the second becomes the pose's sample) or ask again (``rejected``) -> next pose.
``redo`` takes back the last finished pose (its sample is dropped and it is prompted again; at the first pose,
the current one starts over); ``skip`` leaves the current pose out; a pose not taken within
``pose_timeout_s`` is prompted again (``timeout``, then ``pose``). The clock is the frames' source time,
never the wall clock, so a session is deterministic for a given stream and its duration is the operator's.
Thresholds and their reasoning: :mod:`respilot.calibration.hold`.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.hold import HoldThresholds, RestDetector, frame_angles_rad, hold_spread_deg
from respilot.calibration.poses import CalibrationPose, PoseLibrary
from respilot.calibration.recording import CalibrationSample, make_samples
from respilot.errors import InvalidInputError

__all__ = ["COMMANDS", "STATUSES", "GuidedCalibration", "GuidedEvent", "GuidedResult"]

STATUSES = ("pose", "holding", "accepted", "rejected", "skipped", "redo", "timeout", "done", "quit")
"""What a :class:`GuidedEvent` can say, in the order a pose usually sees them."""
COMMANDS = ("redo", "skip", "quit")
"""The operator's commands."""


@dataclass(frozen=True)
class GuidedEvent:
    """One change of the session.

    Attributes:
        status: one of :data:`STATUSES`.
        t_s: source time of the frame it happened at [s].
        index: the pose's position in the library (0-based), -1 for ``done`` and ``quit``.
        pose_id: that pose's id ("" for ``done`` and ``quit``).
        message: what to tell the operator (the instruction for ``pose``, the reason for ``rejected``, ...).
    """

    status: str
    t_s: float
    index: int
    pose_id: str
    message: str = ""


@dataclass(frozen=True)
class GuidedResult:
    """What a guided session recorded.

    Attributes:
        samples: one per accepted pose, in library order.
        skipped: ids of the poses left out.
        attempts: per pose id, how many holds were collected (accepted or rejected).
        spread_deg: per accepted pose id, the largest glove-angle standard deviation of its hold [deg].
        rejected, timeouts, redos: how often a hold was rejected, a pose timed out, a redo was asked.
        started_s, finished_s: source times of the first prompt and of the end [s].
        quit: whether the operator quit before the end.
    """

    samples: tuple[CalibrationSample, ...]
    skipped: tuple[str, ...]
    attempts: dict[str, int]
    spread_deg: dict[str, float]
    rejected: int
    timeouts: int
    redos: int
    started_s: float
    finished_s: float
    quit: bool

    @property
    def duration_s(self) -> float:
        """The session's length in source time [s]: first prompt to the end."""
        return self.finished_s - self.started_s


@dataclass
class _Hold:
    start_s: float
    angles: list[NDArray[np.float64]] = field(default_factory=list)
    keypoints: list[NDArray[np.float64] | None] = field(default_factory=list)


class GuidedCalibration:
    """The guided-calibration state machine for one operator and one pose library (see the module docstring).

    Args:
        library: the poses, prompted in library order.
        thresholds: rest, hold and timeout thresholds (default: the documented constants).
    """

    def __init__(self, library: PoseLibrary, *, thresholds: HoldThresholds | None = None) -> None:
        if not library.poses:
            raise InvalidInputError(f"pose library {library.id!r} has no poses to calibrate on")
        self.library = library
        self.thresholds = thresholds if thresholds is not None else HoldThresholds()
        self._rest = RestDetector(self.thresholds)
        self._queue: deque[int] = deque(range(len(library)))
        self._history: list[int] = []
        self._taken: dict[int, tuple[NDArray[np.float64], NDArray[np.float64] | None, float]] = {}
        self._skipped: set[int] = set()
        self._attempts: dict[str, int] = {}
        self._counts = {"rejected": 0, "timeouts": 0, "redos": 0}
        self._hold: _Hold | None = None
        self._now_s: float | None = None
        self._started_s: float | None = None
        self._finished_s: float | None = None
        self._quit = False
        self._prompt_s = 0.0
        self._moved = False  # since the prompt: the hand left the previous pose
        self._listen_from_s = -np.inf  # the wait ignores frames before this (the operator reacting)

    # ------------------------------------------------------------------ state
    @property
    def started(self) -> bool:
        return self._started_s is not None

    @property
    def finished(self) -> bool:
        return self._finished_s is not None

    @property
    def current(self) -> CalibrationPose | None:
        """The pose being prompted (None before the first frame and after the end)."""
        return None if self.finished or not self.started else self.library.poses[self._queue[0]]

    @property
    def current_index(self) -> int:
        return -1 if self.current is None else self._queue[0]

    @property
    def hold_progress(self) -> float:
        """How much of the current hold is collected, 0..1 (0 while waiting for the hand)."""
        if self._hold is None or self._now_s is None:
            return 0.0
        return min(1.0, (self._now_s - self._hold.start_s) / self.thresholds.hold_window_s)

    @property
    def now_s(self) -> float | None:
        """The source time of the newest frame fed."""
        return self._now_s

    # ------------------------------------------------------------------ inputs
    def feed(
        self,
        t_s: float,
        glove_angles_rad: NDArray[np.float64] | None = None,
        keypoints_palm_m: NDArray[np.float64] | None = None,
    ) -> list[GuidedEvent]:
        """One frame at source time ``t_s`` [s]; the first frame starts the session. Frames older than the
        newest are ignored (a reordered packet); the events this frame caused are returned."""
        if not np.isfinite(t_s):
            raise InvalidInputError(f"a calibration frame's time must be finite, got {t_s}")
        if self.finished or (self._now_s is not None and t_s <= self._now_s):
            return []
        angles = frame_angles_rad(glove_angles_rad, keypoints_palm_m)
        if angles.shape != (20,):
            raise InvalidInputError(f"a calibration frame needs 20 glove angles, got shape {angles.shape}")
        events: list[GuidedEvent] = []
        gap_s = None if self._now_s is None else t_s - self._now_s
        self._now_s = float(t_s)
        if self._started_s is None:
            self._started_s = self._now_s
            events += self._prompt("")
        if gap_s is not None and gap_s > self.thresholds.max_frame_gap_s:
            self._rest.clear()
            if self._hold is not None:
                self._hold = None
                events.append(self._event("rejected", f"no frames for {gap_s:.2f} s: hold the pose again"))
        if self._now_s >= self._listen_from_s:
            self._rest.push(self._now_s, angles)
        if self._hold is not None:
            events += self._collect(angles, keypoints_palm_m)
        else:
            events += self._wait_for_rest()
        return events

    def command(self, name: str) -> list[GuidedEvent]:
        """An operator command (:data:`COMMANDS`); it takes effect at the newest frame's time."""
        if name not in COMMANDS:
            raise InvalidInputError(f"unknown calibration command {name!r}; known: {', '.join(COMMANDS)}")
        if not self.started or self.finished:
            return []
        if name == "quit":
            self._quit = True
            return self._finish("quit", "the operator quit")
        if name == "skip":
            index = self._queue.popleft()
            self._skipped.add(index)
            self._history.append(index)
            pose_id = self.library.poses[index].id
            events = [GuidedEvent("skipped", self._t(), index, pose_id, "left out (calibrating without it is weaker)")]
            return events + self._next()
        self._counts["redos"] += 1
        if self._history:
            index = self._history.pop()
            self._taken.pop(index, None)
            self._skipped.discard(index)
            self._queue.appendleft(index)
            events = [self._event("redo", "again: the previous pose")]
        else:
            events = [self._event("redo", "again: this pose from the start")]
        return events + self._prompt("")

    def result(self) -> GuidedResult:
        """What was recorded so far (the samples of the accepted poses, in library order)."""
        order = sorted(self._taken)
        ids = [self.library.poses[i].id for i in order]
        angles = np.array([self._taken[i][0] for i in order]).reshape(len(order), 20)
        kps = [self._taken[i][1] for i in order]
        keypoints = np.stack([k for k in kps if k is not None]) if order and all(k is not None for k in kps) else None
        samples = make_samples(self.library, ids, angles, keypoints) if order else ()
        started = self._started_s if self._started_s is not None else 0.0
        finished = self._finished_s if self._finished_s is not None else (self._now_s or started)
        return GuidedResult(
            samples=tuple(samples),
            skipped=tuple(self.library.poses[i].id for i in sorted(self._skipped)),
            attempts=dict(self._attempts),
            spread_deg={self.library.poses[i].id: self._taken[i][2] for i in order},
            rejected=self._counts["rejected"],
            timeouts=self._counts["timeouts"],
            redos=self._counts["redos"],
            started_s=started,
            finished_s=finished,
            quit=self._quit,
        )

    # ------------------------------------------------------------------ steps
    def _t(self) -> float:
        return self._now_s if self._now_s is not None else 0.0

    def _event(self, status: str, message: str = "") -> GuidedEvent:
        pose = self.current
        return GuidedEvent(status, self._t(), self.current_index, "" if pose is None else pose.id, message)

    def _prompt(self, note: str) -> list[GuidedEvent]:
        self._hold, self._moved, self._prompt_s = None, False, self._t()
        pose = self.current
        assert pose is not None
        text = pose.instruction if not note else f"{note}: {pose.instruction}"
        return [self._event("pose", text)]

    def _next(self) -> list[GuidedEvent]:
        if not self._queue:
            return self._finish("done", self._summary())
        return self._prompt("")

    def _finish(self, status: str, message: str) -> list[GuidedEvent]:
        self._hold = None
        self._finished_s = self._t()
        return [GuidedEvent(status, self._t(), -1, "", message)]

    def _summary(self) -> str:
        text = f"{len(self._taken)} of {len(self.library)} poses taken"
        if self._skipped:
            skipped = ", ".join(self.library.poses[i].id for i in sorted(self._skipped))
            text += f"; skipped {skipped} (the fingers they label reach less of the robot's workspace)"
        return text

    def _wait_for_rest(self) -> list[GuidedEvent]:
        events: list[GuidedEvent] = []
        if self._rest.moving:
            self._moved = True
        elapsed_s = self._t() - self._prompt_s
        if elapsed_s >= self.thresholds.pose_timeout_s:
            self._counts["timeouts"] += 1
            moved = self._moved
            events.append(self._event("timeout", f"not taken within {self.thresholds.pose_timeout_s:.0f} s"))
            events += self._prompt("again")
            self._moved = moved
            return events
        already_there = elapsed_s >= self.thresholds.still_start_s
        if self._t() >= self._listen_from_s and self._rest.at_rest and (self._moved or already_there):
            self._hold = _Hold(self._t())
            pose = self.current
            assert pose is not None
            self._attempts[pose.id] = self._attempts.get(pose.id, 0) + 1
            events.append(self._event("holding", f"hold still for {self.thresholds.hold_window_s:.1f} s"))
        return events

    def _collect(self, angles: NDArray[np.float64], keypoints: NDArray[np.float64] | None) -> list[GuidedEvent]:
        hold = self._hold
        assert hold is not None
        hold.angles.append(angles)
        hold.keypoints.append(None if keypoints is None else np.asarray(keypoints, dtype=np.float64))
        if self._t() - hold.start_s < self.thresholds.hold_window_s - 1e-9:
            return []
        self._hold = None
        stacked = np.stack(hold.angles)
        spread_deg, channel = hold_spread_deg(stacked)
        if spread_deg > self.thresholds.steady_std_deg:
            self._counts["rejected"] += 1
            self._rest.clear()  # the wait starts over once the operator had time to react
            self._listen_from_s = self._t() + self.thresholds.response_s
            return [
                self._event(
                    "rejected",
                    f"unsteady ({channel} varied {spread_deg:.1f} deg, at most "
                    f"{self.thresholds.steady_std_deg:.1f} deg): hold again",
                )
            ]
        kps = hold.keypoints
        mean_keypoints = np.mean(np.stack([k for k in kps if k is not None]), axis=0) if all(k is not None for k in kps) else None
        index = self._queue.popleft()
        self._taken[index] = (stacked.mean(axis=0), mean_keypoints, spread_deg)
        self._history.append(index)
        pose_id = self.library.poses[index].id
        events = [GuidedEvent("accepted", self._t(), index, pose_id, f"steady within {spread_deg:.1f} deg")]
        return events + self._next()
