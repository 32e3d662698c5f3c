"""Frames and toggle presses arriving over Zenoh, as the control loop's frame and toggle sources.

Where this sits: a glove or tracker publishes :class:`~respilot.transport.messages.HandFrameMessage` s on
``respilot/<robot>/hand_frame``; :class:`ZenohFrameSource` subscribes, decodes each on Zenoh's thread and
keeps the newest (in a :class:`~respilot.io.live_frames.LiveFrameSource`, the base of every live source), which
:class:`~respilot.pipeline.loop.LoopRunner` takes with ``poll``. Each frame is
stamped with this process's ``time.monotonic()`` when it arrived (the device's own time is kept in the
message), so the frame times are on the host's clock whatever the device's clock says. A payload that
cannot be decoded is counted and its error kept (:attr:`ZenohFrameSource.last_error`); it never raises
into Zenoh's thread or the loop. :attr:`ZenohFrameSource.status` says whether frames flow: ``waiting``
(none yet), ``live``, or ``stalled`` (none for more than ``stall_timeout_s``); when messages overtake each
other, the frame with the highest ``seq`` is kept and the older ones are counted ``stale``.

:class:`ZenohToggleSource` does the same for toggle presses: a live source (``live = True``) whose events
are stamped on ``time.monotonic()`` at arrival.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Collection
from typing import Any, ClassVar

from respilot.errors import InvalidInputError
from respilot.io.live_frames import FRAME_SOURCE_STATUSES, LiveFrameSource, ReceivedFrame
from respilot.io.toggle_events import ContextManagedSource, ToggleEvent
from respilot.transport.keys import hand_frame_key, toggle_key
from respilot.transport.messages import HandFrameMessage, ToggleMessage, decode_message, to_hand_frame, to_toggle_event

__all__ = ["FRAME_SOURCE_STATUSES", "ReceivedFrame", "ZenohFrameSource", "ZenohToggleSource"]


class ZenohFrameSource(LiveFrameSource):
    """The newest hand frame received on ``respilot/<robot>/hand_frame`` (a :class:`~respilot.pipeline.loop.FrameSource`).

    A :class:`~respilot.io.live_frames.LiveFrameSource`: counters, :attr:`status`, :attr:`latest`,
    :meth:`origin_of` and the reorder rule (the frame with the highest ``seq`` is kept) come from there.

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
        super().__init__(stall_timeout_s=stall_timeout_s, keep=keep, clock=clock, on_frame=on_frame)
        self.key_expr = key_expr if key_expr is not None else hand_frame_key(robot)
        self.description = self.key_expr
        self._subscriber: Any = session.declare_subscriber(self.key_expr, self._on_sample)

    def _on_sample(self, sample: Any) -> None:
        arrived_s = self.clock()
        try:
            message = decode_message(sample.payload.to_bytes(), HandFrameMessage, str(sample.key_expr))
            frame = to_hand_frame(message, key_expr=str(sample.key_expr), timestamp_s=arrived_s)
        except InvalidInputError as error:
            self._reject(error)
            return
        self._offer(ReceivedFrame(frame, message.seq, message.t_sent_s, message.t_source_s), arrived_s)

    def close(self) -> None:
        """Stop receiving (idempotent)."""
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def __enter__(self) -> ZenohFrameSource:
        return self


class ZenohToggleSource(ContextManagedSource):
    """Toggle presses received on ``respilot/<robot>/toggle`` (a live :class:`~respilot.io.toggle_events.ToggleSource`).

    Each event is stamped with ``time.monotonic()`` at arrival and its ``source`` is ``zenoh:<sender's source>``;
    malformed payloads are counted (``malformed``, ``last_error``), never raised.
    """

    live: ClassVar[bool] = True

    def __init__(
        self,
        session: Any,
        robot: str,
        *,
        key_expr: str | None = None,
        clock: Callable[[], float] = time.monotonic,
        accept: Collection[str] | None = None,
    ) -> None:
        self.key_expr = key_expr if key_expr is not None else toggle_key(robot)
        self.accept = None if accept is None else tuple(accept)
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
            if self.accept is not None and event.finger not in self.accept:
                raise InvalidInputError(f"{sample.key_expr}: unknown {event.finger!r}; known: {', '.join(self.accept)}")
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
