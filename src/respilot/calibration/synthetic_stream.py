"""A synthetic operator who follows a guided calibration live: prompts in, 120 Hz hand frames out.

Where this sits: in place of a person wearing a glove. :class:`StreamingOperator` is the motion: told a
status of the session (``notify``), it reacts after :data:`REACTION_S`, moves with minimum jerk over
``move_s`` to its personal version of the prompted pose (:meth:`SyntheticOperator.match`: its own range of
motion plus a fresh matching error per attempt) and holds it with physiological tremor (8-12 Hz, a fraction
of a degree) and glove noise; ``frames`` gives its next frames on its own source clock. Optionally it
misbehaves once: at ``unsteady_pose``, as soon as the hold starts, its active fingers sag toward the open
hand at ``drift_deg_per_s`` until the hold is rejected; then it goes back into the pose and holds still. And
it can change its mind once: when ``redo_pose`` is accepted it asks for a ``redo`` (``commands``).

:func:`stream_operator` runs it over Zenoh: it follows the calibration StatusMessages
(:mod:`respilot.calibration.guided_link`) and publishes :class:`~respilot.transport.messages.HandFrameMessage` s,
``speed`` times faster than real time while the frames' source times advance by the real 1/rate per frame
(the calibrator's clock is the source time, so a sped-up session lasts as long in source time as a real one).
"""

from __future__ import annotations

import queue
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from respilot.calibration.guided_link import COMPONENT, parse_status_message, publish_calibration_command
from respilot.calibration.operator import SyntheticOperator
from respilot.calibration.poses import PoseLibrary
from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.glove import GLOVE_CHANNELS, HUMAN_RANGE_RAD
from respilot.hands.human_poses import OPEN, min_jerk

__all__ = ["REACTION_S", "StreamingOperator", "stream_operator"]

REACTION_S = 0.35
"""From seeing a prompt to starting to move [s]: a simple visual reaction (~0.25 s) plus a glance at the pose."""
RESETTLE_S = 0.5
"""How long the operator takes to go back into a pose after "hold again" [s]."""


class StreamingOperator:
    """The motion of a synthetic operator during a guided calibration (see the module docstring).

    Args:
        operator: who (hand size, personal range, matching error).
        library: the pose library being calibrated.
        rate_hz: frame rate of the simulated glove.
        t0_s: source time of the first frame [s].
        move_s: duration of a move to a pose [s].
        tremor_deg, noise_deg: tremor amplitude and glove noise standard deviation [deg].
        unsteady_pose: a pose id held unsteadily the first time (None: always steady).
        drift_deg_per_s: how fast the fingers sag on that hold [deg/s].
        redo_pose: a pose id whose first acceptance the operator takes back with a ``redo`` command (None: none).
        keypoints: whether frames carry keypoints as well as glove angles.
    """

    def __init__(
        self,
        operator: SyntheticOperator,
        library: PoseLibrary,
        *,
        rate_hz: float = 120.0,
        t0_s: float = 0.0,
        move_s: float = 1.0,
        tremor_deg: float = 0.3,
        noise_deg: float = 0.1,
        unsteady_pose: str | None = None,
        drift_deg_per_s: float = 8.0,
        redo_pose: str | None = None,
        keypoints: bool = True,
    ) -> None:
        if not rate_hz > 0 or not move_s > 0:
            raise InvalidInputError(f"rate_hz and move_s must be positive, got {rate_hz} and {move_s}")
        for pose_id in (unsteady_pose, redo_pose):
            if pose_id is not None:
                library.pose(pose_id)  # an unknown id fails here, naming the known ones
        self.redo_pose = redo_pose
        self.commands: list[str] = []  # commands the operator gives (the stream sends them)
        self.operator, self.library = operator, library
        self.rate_hz, self.move_s, self.keypoints = float(rate_hz), float(move_s), keypoints
        self.unsteady_pose, self.drift_rad_per_s = unsteady_pose, float(np.deg2rad(drift_deg_per_s))
        self.noise_rad = float(np.deg2rad(noise_deg))
        self._rng = np.random.default_rng([operator.seed, 3])
        self._tremor_rad = np.deg2rad(tremor_deg)
        self._tremor_hz = self._rng.uniform(8.0, 12.0, size=len(GLOVE_CHANNELS))
        self._tremor_phase = self._rng.uniform(0.0, 2 * np.pi, size=len(GLOVE_CHANNELS))
        self._t0_s, self._k = float(t0_s), 0
        rest = operator.personal(OPEN)
        self._from, self._to = rest.copy(), rest.copy()
        self._move_start_s, self._move_len_s = -np.inf, self.move_s
        self._drift: NDArray[np.float64] | None = None  # per-channel direction and cap while sagging
        self._drift_start_s = 0.0
        self._misbehaved = False
        self._pose_id = ""
        self.finished = False
        self.attempts = 0
        self.targets: dict[str, NDArray[np.float64]] = {}  # per pose id, the angles its latest prompt aimed at

    @property
    def t_s(self) -> float:
        """Source time of the next frame [s]."""
        return self._t0_s + self._k / self.rate_hz

    def _base(self, t_s: float) -> NDArray[np.float64]:
        s = np.clip((t_s - self._move_start_s) / self._move_len_s, 0.0, 1.0)
        angles = self._from + float(min_jerk(np.asarray(s))) * (self._to - self._from)
        if self._drift is not None:
            sag = self.drift_rad_per_s * max(0.0, t_s - self._drift_start_s)
            angles = angles + np.sign(self._drift) * np.minimum(sag, np.abs(self._drift))
        return angles

    def notify(self, status: str, pose_id: str = "") -> None:
        """What the calibration said (``pose``, ``rejected``, ``done``, ...); the operator reacts from the next frame."""
        now = self.t_s
        if status in ("done", "quit"):
            self.finished = True
            return
        if status == "accepted" and pose_id == self.redo_pose:
            self.redo_pose = None  # not happy with it, once
            self.commands.append("redo")
        if status == "pose" and pose_id:
            pose = self.library.pose(pose_id)
            self._from = self._base(now)
            self._to = self.operator.match(pose.human_angles_rad, self._rng)
            self._move_start_s, self._move_len_s = now + REACTION_S, self.move_s
            self._pose_id = pose_id
            self.targets[pose_id] = self._to
            self.attempts += 1
            self._drift = None
        elif status == "holding" and pose_id == self.unsteady_pose == self._pose_id and not self._misbehaved:
            # relaxes as soon as the hold starts: the active fingers sag toward the open hand
            pose = self.library.pose(pose_id)
            active = np.array([any(c.startswith(f) for f in pose.active_fingers) for c in GLOVE_CHANNELS])
            self._drift = np.where(active, self.operator.personal(OPEN) - self._to, 0.0)
            self._drift_start_s = now
        elif status == "rejected" and pose_id == self._pose_id:
            # hold again: back into the pose, and still this time
            self._from = self._base(now)
            if self._drift is not None:
                self._misbehaved = True
                self._drift = None
            self._move_start_s, self._move_len_s = now + REACTION_S, RESETTLE_S

    def frames(self, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None]:
        """The next ``n`` frames: source times (n,) [s], glove angles (n, 20) [rad], keypoints (n, 21, 3) [m] or None."""
        times = self._t0_s + (self._k + np.arange(n)) / self.rate_hz
        self._k += n
        base = np.stack([self._base(float(t)) for t in times])
        tremor = self._tremor_rad * np.sin(2 * np.pi * self._tremor_hz * times[:, None] + self._tremor_phase)
        noise = self._rng.normal(scale=self.noise_rad, size=base.shape)
        angles = np.clip(base + tremor + noise, HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1])
        points = self.operator.hand.keypoints(angles) if self.keypoints else None
        return times, angles, points


def stream_operator(
    session: Any,
    robot: str,
    streaming: StreamingOperator,
    *,
    speed: float = 1.0,
    chunk: int = 6,
    wait_s: float = 30.0,
    max_wall_s: float = 900.0,
    say: Any = None,
) -> int:
    """Run ``streaming`` over Zenoh until the calibration says ``done`` or ``quit`` (or ``max_wall_s`` passes).

    Frames go out in chunks of ``chunk`` (the keypoints of a chunk are computed together), paced at
    ``rate_hz * speed`` on the wall clock. Returns the number of frames sent.

    Raises:
        InvalidInputError: ``speed`` is not positive, or no calibration subscribed within ``wait_s``.
    """
    from respilot.transport.keys import status_key
    from respilot.transport.messages import StatusMessage, decode_message
    from respilot.transport.sinks import ZenohFramePublisher, wait_for_subscribers

    if not speed > 0:
        raise InvalidInputError(f"speed must be positive, got {speed}")
    heard: queue.Queue[tuple[str, str]] = queue.Queue()

    def on_status(sample: Any) -> None:
        try:
            message = decode_message(sample.payload.to_bytes(), StatusMessage, str(sample.key_expr))
        except InvalidInputError:
            return
        if message.component == COMPONENT:
            parsed = parse_status_message(message.status, message.message)
            heard.put((parsed.status, parsed.pose_id))

    subscriber = session.declare_subscriber(status_key(robot), on_status)
    publisher = ZenohFramePublisher(session, robot, block=True)
    try:
        if not wait_for_subscribers(publisher.publisher, wait_s):
            raise InvalidInputError(f"no calibration subscribed to {publisher.key_expr} within {wait_s:.0f} s")
        start = time.monotonic()
        period_s = 1.0 / (streaming.rate_hz * speed)
        while not streaming.finished and time.monotonic() - start < max_wall_s:
            while True:
                try:
                    status, pose_id = heard.get_nowait()
                except queue.Empty:
                    break
                if say is not None and status == "pose":
                    say(f"operator: making {pose_id}")
                streaming.notify(status, pose_id)
            for command in streaming.commands:
                publish_calibration_command(session, robot, command, source="synthetic-operator")
            streaming.commands.clear()
            times, angles, points = streaming.frames(chunk)
            for k in range(chunk):
                due = start + (publisher.sent + 1) * period_s
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                publisher.publish(HandFrame(float(times[k]), angles[k], None if points is None else points[k]))
        return publisher.sent
    finally:
        publisher.close()
        subscriber.undeclare()
