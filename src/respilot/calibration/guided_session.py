"""A guided calibration run live: frames in from a source, prompts out to screens, commands back.

Where this sits: between the frame source (:class:`~respilot.transport.sources.ZenohFrameSource`, whose
``on_frame`` calls :meth:`GuidedSession.put_frame`) and the fit. :meth:`GuidedSession.run` feeds the frames,
oldest first and on their source time, to :class:`~respilot.calibration.guided.GuidedCalibration`, shows
every event on the prompters (:class:`~respilot.calibration.prompt.CalibrationPrompter`), writes the pose's
picture (:class:`~respilot.calibration.pose_image.PoseImageWriter`), publishes the event
(:class:`~respilot.calibration.guided_link.CalibrationStatusPublisher`) and passes the operator's commands
(from the prompters and from the network) back to the state machine, until the session is done or quit.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Callable, Sequence
from typing import Any

from respilot.calibration.guided import GuidedCalibration, GuidedEvent, GuidedResult
from respilot.calibration.hold import HoldThresholds
from respilot.calibration.pose_image import human_keypoints_m
from respilot.calibration.poses import PoseLibrary
from respilot.calibration.prompt import CalibrationPrompter
from respilot.errors import InvalidInputError

__all__ = ["GuidedSession", "state_text"]

_PROGRESS_STEP = 0.1  # of a hold: how often progress is shown
_POLL_S = 0.01  # how often the command sources are asked [s, wall clock]
_LAG_NOTICE_S = 1.0  # falling this far behind the frames is worth a notice [s]


def state_text(event: GuidedEvent, library: PoseLibrary) -> str:
    """The line a prompter shows for ``event``."""
    if event.status == "pose":
        active = ", ".join(library.poses[event.index].active_fingers)
        return f"calibrates {active}: move into the pose and hold still"
    return f"{event.status}: {event.message}" if event.message else event.status


class GuidedSession:
    """One live guided calibration (see the module docstring).

    Args:
        library: the poses.
        prompters: screens and keys of the operator (terminal, browser, ...).
        publisher: publishes each event (a CalibrationStatusPublisher), or None.
        commands: further command sources with ``poll_commands()`` (the network), or ().
        images: writes the pose's picture when it is prompted (a PoseImageWriter), or None.
        thresholds: rest and hold thresholds (default: the documented constants).
        say: where notices go (waiting for frames, malformed frames), or None.
    """

    def __init__(
        self,
        library: PoseLibrary,
        *,
        prompters: Sequence[CalibrationPrompter] = (),
        publisher: Any = None,
        commands: Sequence[Any] = (),
        images: Any = None,
        thresholds: HoldThresholds | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.library = library
        self.machine = GuidedCalibration(library, thresholds=thresholds)
        self.prompters = tuple(prompters)
        self.publisher = publisher
        self.commands = tuple(commands)
        self.images = images
        self.say = say or (lambda text: None)
        self.events: list[GuidedEvent] = []
        self.frames_fed = 0
        self._frames: queue.Queue[tuple[float, Any, Any, float]] = queue.Queue()
        self.max_lag_s = 0.0  # the most the session fell behind the frames' sending (wall clock) [s]
        self._shown_progress = -1.0
        self._last_index = 0
        self._next_poll_s = 0.0
        self._keypoints = [human_keypoints_m(library, i) for i in range(len(library))]

    def put_frame(self, t_source_s: float, glove_angles_rad: Any, keypoints_palm_m: Any, t_sent_s: float = math.nan) -> None:
        """Queue one frame (any thread): its source time [s], glove angles (20,) [rad] and/or keypoints (21, 3) [m]
        and, when known, the sender's ``time.time()`` at sending (to tell how far the session lags behind)."""
        self._frames.put((float(t_source_s), glove_angles_rad, keypoints_palm_m, float(t_sent_s)))

    def on_received(self, received: Any) -> None:
        """A :class:`~respilot.io.live_frames.ReceivedFrame` arrived (a live source's ``on_frame``). Its clock is the
        device's sample time; a source without one (the Manus ROS 2 message has none) gives the sender's send
        time, else the arrival time."""
        frame = received.frame
        t_s = next((t for t in (received.t_source_s, received.t_sent_s) if math.isfinite(t)), frame.timestamp_s)
        self.put_frame(t_s, frame.glove_angles_rad, frame.keypoints_palm_m, received.t_sent_s)

    def _show(self, index: int, text: str) -> None:
        if index < 0:  # progress of the current pose, or the end: shown with the last pose
            index = self.machine.current_index if self.machine.current_index >= 0 else self._last_index
        self._last_index = index
        pose = self.library.poses[index]
        for prompter in self.prompters:
            prompter.show_calibration_pose(
                index, len(self.library), pose.id, pose.instruction, pose.robot_q_rad, self._keypoints[index], text
            )

    def _handle(self, events: list[GuidedEvent]) -> None:
        for event in events:
            self.events.append(event)
            # the network first: a remote operator reacts at once, while the picture is drawn (frames queue meanwhile)
            if self.publisher is not None:
                self.publisher.publish(event)
            if event.status in ("pose", "holding", "rejected"):
                self._shown_progress = -1.0
            self._show(event.index, state_text(event, self.library))
            if event.status == "pose" and self.images is not None:
                self.images.show(event.index)

    def _progress(self) -> None:
        progress = self.machine.hold_progress
        if progress <= 0 or progress - self._shown_progress < _PROGRESS_STEP:
            return
        self._shown_progress = progress
        window_s = self.machine.thresholds.hold_window_s
        bar = "#" * round(10 * progress)
        self._show(-1, f"holding [{bar:<10}] {progress * window_s:.1f}/{window_s:.1f} s")

    def _poll_commands(self) -> None:
        now = time.monotonic()
        if now < self._next_poll_s:
            return
        self._next_poll_s = now + _POLL_S
        for source in (*self.prompters, *self.commands):
            for name in source.poll_commands():
                self._handle(self.machine.command(name))

    def run(
        self, *, timeout_s: float = 1800.0, notice_s: float = 5.0, first_frame: Callable[[], object] | None = None
    ) -> GuidedResult:
        """Run until the session is done or quit; returns what it recorded.

        Args:
            timeout_s: wall-clock limit of the whole session [s] (a safety net, not the pose timeout).
            notice_s: with no frame for this long, say so (and again every ``notice_s``).
            first_frame: called once when the first frame arrives, before it starts the session (to wait
                for the status subscribers, so the first prompt reaches them).

        Raises:
            InvalidInputError: the session did not end within ``timeout_s``.
        """
        start = last_frame = time.monotonic()
        noticed, lagged = start, -math.inf
        while not self.machine.finished:
            now = time.monotonic()
            if now - start > timeout_s:
                raise InvalidInputError(
                    f"guided calibration did not finish within {timeout_s:.0f} s "
                    f"({len(self.machine.result().samples)} of {len(self.library)} poses taken)"
                )
            try:
                t_s, angles, keypoints, t_sent_s = self._frames.get(timeout=0.05)
            except queue.Empty:
                if now - max(last_frame, noticed) > notice_s:
                    noticed = now
                    self.say(f"no hand frames for {now - last_frame:.0f} s ...")
                self._poll_commands()
                continue
            last_frame = time.monotonic()
            lag_s = time.time() - t_sent_s
            if lag_s > self.max_lag_s:  # NaN (not known) never is
                self.max_lag_s = lag_s
                if lag_s > _LAG_NOTICE_S and last_frame - lagged > notice_s:
                    lagged = last_frame
                    self.say(f"the session is {lag_s:.1f} s behind the frames (the prompts reach the operator late)")
            if not self.machine.started and first_frame is not None:
                first_frame()
            try:
                events = self.machine.feed(t_s, angles, keypoints)
            except InvalidInputError as error:
                self.say(f"frame ignored: {error}")
                continue
            self.frames_fed += 1
            self._handle(events)
            self._progress()
            self._poll_commands()
        return self.machine.result()
