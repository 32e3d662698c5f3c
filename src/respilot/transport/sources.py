"""Frames and toggle presses arriving over Zenoh, as the control loop's frame and toggle sources.

Where this sits: a glove or tracker publishes :class:`~respilot.transport.messages.HandFrameMessage` s on
``respilot/<robot>/hand_frame``; :class:`ZenohFrameSource` subscribes, decodes each on Zenoh's thread and
keeps the newest, which :class:`~respilot.pipeline.loop.LoopRunner` takes with ``poll``. Each frame is
stamped with this process's ``time.monotonic()`` when it arrived (the device's own time is kept in the
message), so the frame times are on the host's clock whatever the device's clock says. A payload that
cannot be decoded is counted and its error kept (:attr:`ZenohFrameSource.last_error`); it never raises
into Zenoh's thread or the loop. :attr:`ZenohFrameSource.status` says whether frames flow: ``waiting``
(none yet), ``live``, or ``stalled`` (none for more than ``stall_timeout_s``).

:class:`ZenohToggleSource` does the same for toggle presses: a live source (``live = True``) whose events
are stamped on ``time.monotonic()`` at arrival.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.io.toggle_events import ContextManagedSource, ToggleEvent
from respilot.transport.keys import hand_frame_key, toggle_key
from respilot.transport.messages import HandFrameMessage, ToggleMessage, decode_message, to_hand_frame, to_toggle_event

__all__ = ["FRAME_SOURCE_STATUSES", "ReceivedFrame", "ZenohFrameSource", "ZenohToggleSource"]

FRAME_SOURCE_STATUSES = ("waiting", "live", "stalled")


class ReceivedFrame(NamedTuple):
    """A frame as it arrived: ``frame`` (stamped with the arrival time), ``seq`` and ``t_sent_s`` of its message."""

    frame: HandFrame
    seq: int
    t_sent_s: float
    t_source_s: float


class ZenohFrameSource:
    """The newest hand frame received on ``respilot/<robot>/hand_frame`` (a :class:`~respilot.pipeline.loop.FrameSource`).

    Args:
        session: an open ``zenoh.Session`` (not closed here).
        robot: the robot name in the key.
        stall_timeout_s: with no frame for longer than this, :attr:`status` is ``stalled``.
        keep: how many received frames :attr:`history` keeps (0: none; a recorder or a test sets it).
        clock: the receiving clock (``time.monotonic``).
        key_expr: another key to subscribe on instead.
        on_frame: called with each frame as it arrives, on Zenoh's thread (to wake a waiting consumer);
            its exceptions are counted in ``callback_errors``.
    """

    def __init__(
        self,
        session: Any,
        robot: str,
        *,
        stall_timeout_s: float = 0.1,
        keep: int = 0,
        clock: Callable[[], float] = time.monotonic,
        key_expr: str | None = None,
        on_frame: Callable[[ReceivedFrame], None] | None = None,
    ) -> None:
        if not stall_timeout_s > 0:
            raise InvalidInputError(f"stall_timeout_s must be positive, got {stall_timeout_s}")
        self.key_expr = key_expr if key_expr is not None else hand_frame_key(robot)
        self.stall_timeout_s = float(stall_timeout_s)
        self.clock = clock
        self.received = 0
        self.malformed = 0
        self.last_error = ""
        self.callback_errors = 0
        self.on_frame = on_frame
        self.history: deque[ReceivedFrame] = deque(maxlen=max(int(keep), 0))
        self._lock = threading.Lock()
        self._latest: ReceivedFrame | None = None
        self._latest_s: float | None = None
        self._by_stamp: dict[float, ReceivedFrame] = {}
        self._recent: deque[float] = deque()
        self._subscriber = session.declare_subscriber(self.key_expr, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        arrived_s = self.clock()
        try:
            message = decode_message(sample.payload.to_bytes(), HandFrameMessage, str(sample.key_expr))
            frame = to_hand_frame(message, key_expr=str(sample.key_expr), timestamp_s=arrived_s)
        except InvalidInputError as error:
            with self._lock:
                self.malformed += 1
                self.last_error = str(error)
            return
        received = ReceivedFrame(frame, message.seq, message.t_sent_s, message.t_source_s)
        with self._lock:
            self.received += 1
            self._latest, self._latest_s = received, arrived_s
            self.history.append(received)
            self._by_stamp[arrived_s] = received
            self._recent.append(arrived_s)
            while len(self._recent) > 64:  # enough for the frames a slow solve can be behind
                self._by_stamp.pop(self._recent.popleft(), None)
        if self.on_frame is not None:
            try:
                self.on_frame(received)
            except Exception:  # never into Zenoh's thread
                with self._lock:
                    self.callback_errors += 1

    def poll(self, now_s: float) -> HandFrame | None:
        """The newest frame received (None before the first); ``now_s`` is not needed: arrival decides."""
        with self._lock:
            return None if self._latest is None else self._latest.frame

    @property
    def latest(self) -> ReceivedFrame | None:
        """The newest frame with its message's sequence number and send time."""
        with self._lock:
            return self._latest

    def origin_of(self, timestamp_s: float) -> ReceivedFrame | None:
        """The received frame stamped ``timestamp_s`` (a pipeline result's ``frame_timestamp_s``), if still known."""
        with self._lock:
            return self._by_stamp.get(timestamp_s)

    @property
    def status(self) -> str:
        """``waiting`` (nothing received), ``live`` or ``stalled`` (nothing for more than ``stall_timeout_s``)."""
        with self._lock:
            last = self._latest_s
        if last is None:
            return "waiting"
        return "stalled" if self.clock() - last > self.stall_timeout_s else "live"

    def close(self) -> None:
        """Stop receiving (idempotent)."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def __enter__(self) -> ZenohFrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ZenohToggleSource(ContextManagedSource):
    """Toggle presses received on ``respilot/<robot>/toggle`` (a live :class:`~respilot.io.toggle_events.ToggleSource`).

    Each event is stamped with ``time.monotonic()`` at arrival and its ``source`` is ``zenoh:<sender's source>``;
    malformed payloads are counted (``malformed``, ``last_error``), never raised.
    """

    live: ClassVar[bool] = True

    def __init__(
        self, session: Any, robot: str, *, key_expr: str | None = None, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.key_expr = key_expr if key_expr is not None else toggle_key(robot)
        self.clock = clock
        self.malformed = 0
        self.last_error = ""
        self._lock = threading.Lock()
        self._pending: deque[ToggleEvent] = deque()
        self._subscriber: Any = session.declare_subscriber(self.key_expr, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        arrived_s = self.clock()
        try:
            message = decode_message(sample.payload.to_bytes(), ToggleMessage, str(sample.key_expr))
            event = to_toggle_event(message, key_expr=str(sample.key_expr), timestamp_s=arrived_s)
        except InvalidInputError as error:
            with self._lock:
                self.malformed += 1
                self.last_error = str(error)
            return
        with self._lock:
            self._pending.append(ToggleEvent(event.timestamp_s, event.finger, f"zenoh:{event.source}"))

    def poll(self, now_s: float) -> list[ToggleEvent]:
        """The events that arrived up to ``now_s`` (``time.monotonic()`` clock), oldest first, each once."""
        due = []
        with self._lock:
            while self._pending and self._pending[0].timestamp_s <= now_s:
                due.append(self._pending.popleft())
        return due

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
