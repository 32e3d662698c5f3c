"""The newest frame of a live stream, shared by every live frame source.

Where this sits: a live source (Zenoh, a glove's ROS 2 topic, a JSON-lines socket) decodes each message on
its own thread and hands the frame to :meth:`LiveFrameSource._offer`; the control loop takes the newest with
:meth:`LiveFrameSource.poll`. Everything a source needs to be watched from outside lives here:

- each frame is stamped on the receiving host's clock (``clock``, ``time.monotonic`` by default) when it
  arrived, so frame times are on the host's clock whatever the device's clock says (the device's own time
  and the sender's send time travel along in :class:`ReceivedFrame`);
- counters: ``received`` (frames decoded), ``malformed`` (messages that could not be decoded, the newest
  reason in ``last_error``), ``stale`` (frames dropped because a newer one was already kept),
  ``callback_errors`` (exceptions of ``on_frame``, which never reach the receiving thread);
- :attr:`LiveFrameSource.status`: ``waiting`` (nothing yet), ``live``, ``stalled`` (nothing for more than
  ``stall_timeout_s``: the stream is open but quiet) or ``disconnected`` (the stream ended: end of file, a
  closed socket; a later frame makes the source live again).

Reordering: messages can overtake each other (two network paths, a retransmission). The kept frame is the
one with the highest sequence number, not the last to arrive: a frame whose ``seq`` is not above the kept
one's is counted ``stale`` and dropped, so the loop never steps back in time. A sender that restarts counts
from zero again; a frame from another stream (``stream``, e.g. a publisher id) or with a ``seq`` more than
``reorder_window`` below the kept one starts afresh instead of being dropped.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Hashable
from typing import NamedTuple, SupportsFloat

from respilot.errors import InvalidInputError
from respilot.frames import HandFrame

__all__ = ["FRAME_SOURCE_STATUSES", "LiveFrameSource", "ReceivedFrame"]

FRAME_SOURCE_STATUSES = ("waiting", "live", "stalled", "disconnected")
"""The values of :attr:`LiveFrameSource.status`."""

_STAMPS_KEPT = 64  # arrival stamps :meth:`LiveFrameSource.origin_of` remembers: the frames a slow solve can be behind


class ReceivedFrame(NamedTuple):
    """A frame as it arrived: ``frame`` (stamped with the arrival time), the message's ``seq``, the sender's
    send time ``t_sent_s`` and the device's own sample time ``t_source_s`` [s] (NaN where the message has none)."""

    frame: HandFrame
    seq: int
    t_sent_s: float
    t_source_s: float


class LiveFrameSource:
    """Base of the live frame sources: the newest frame, its arrival stamp, counters and a status.

    A :class:`~respilot.pipeline.loop.FrameSource`. Subclasses receive on their own thread and call
    :meth:`_offer`, :meth:`_reject` and :meth:`_disconnect`; all methods are thread-safe.

    Args:
        stall_timeout_s: with no frame for longer than this, :attr:`status` is ``stalled`` [s].
        keep: how many accepted frames :attr:`history` keeps (0: none; a recorder or a test sets it).
        clock: the receiving clock (``time.monotonic``).
        on_frame: called with each accepted frame on the receiving thread (to wake a waiting consumer);
            its exceptions are counted in ``callback_errors``.
        reorder_window: a ``seq`` this far below the kept one is a restarted sender, not a late frame.

    ``description`` says where the frames come from (a key expression, a stream), for messages.
    """

    description: str = ""

    def __init__(
        self,
        *,
        stall_timeout_s: float = 0.1,
        keep: int = 0,
        clock: Callable[[], float] = time.monotonic,
        on_frame: Callable[[ReceivedFrame], None] | None = None,
        reorder_window: int = 1000,
    ) -> None:
        if not (isinstance(stall_timeout_s, SupportsFloat) and 0 < float(stall_timeout_s) < math.inf):
            raise InvalidInputError(f"stall_timeout_s must be positive, got {stall_timeout_s}")
        if not (isinstance(reorder_window, int) and reorder_window >= 0):
            raise InvalidInputError(f"reorder_window must be a non-negative integer, got {reorder_window!r}")
        self.stall_timeout_s = float(stall_timeout_s)
        self.clock = clock
        self.on_frame = on_frame
        self._wakeup: Callable[[], None] | None = None
        self.reorder_window = reorder_window
        self.received = 0
        self.malformed = 0
        self.stale = 0
        self.callback_errors = 0
        self.last_error = ""
        self.disconnect_reason = ""
        self.history: deque[ReceivedFrame] = deque(maxlen=max(int(keep), 0))
        self._lock = threading.Lock()
        self._latest: ReceivedFrame | None = None
        self._latest_s: float | None = None
        self._latest_stream: Hashable = None
        self._disconnected = False
        self._by_stamp: dict[float, ReceivedFrame] = {}
        self._recent: deque[float] = deque()

    # -- the receiving side -------------------------------------------------------------------------

    def _offer(self, received: ReceivedFrame, arrived_s: float, *, stream: Hashable = None) -> bool:
        """Keep ``received`` (stamped ``arrived_s``) unless a frame with a higher ``seq`` of the same
        ``stream`` is already kept; whether it was kept."""
        with self._lock:
            self.received += 1
            latest = self._latest
            if (
                latest is not None
                and stream == self._latest_stream
                and latest.seq - self.reorder_window <= received.seq <= latest.seq
            ):
                self.stale += 1
                return False
            self._latest, self._latest_s, self._latest_stream = received, arrived_s, stream
            self._disconnected = False
            self.history.append(received)
            self._by_stamp[arrived_s] = received
            self._recent.append(arrived_s)
            while len(self._recent) > _STAMPS_KEPT:
                self._by_stamp.pop(self._recent.popleft(), None)
        wakeup = self._wakeup
        if wakeup is not None:
            wakeup()
        if self.on_frame is not None:
            try:
                self.on_frame(received)
            except Exception:  # never into the receiving thread
                with self._lock:
                    self.callback_errors += 1
        return True

    def _reject(self, error: object) -> None:
        """Count a message that could not be decoded; ``error`` (an exception or text) becomes ``last_error``."""
        with self._lock:
            self.malformed += 1
            self.last_error = str(error)

    def _disconnect(self, reason: str) -> None:
        """The stream ended (end of file, closed socket): :attr:`status` is ``disconnected`` until a frame comes."""
        with self._lock:
            self._disconnected = True
            self.disconnect_reason = reason

    # -- the consuming side -------------------------------------------------------------------------

    def set_wakeup(self, callback: Callable[[], None] | None) -> None:
        """Call ``callback`` (on the receiving thread) whenever a frame is kept; None stops it. The responsive
        control loop (:class:`~respilot.pipeline.loop.LoopRunner`) waits on it instead of sleeping to its tick."""
        self._wakeup = callback

    def poll(self, now_s: float) -> HandFrame | None:
        """The newest frame received (None before the first); ``now_s`` is not needed: arrival decides."""
        with self._lock:
            return None if self._latest is None else self._latest.frame

    @property
    def latest(self) -> ReceivedFrame | None:
        """The kept frame with its message's sequence number, send time and device time."""
        with self._lock:
            return self._latest

    def origin_of(self, timestamp_s: float) -> ReceivedFrame | None:
        """The received frame stamped ``timestamp_s`` (a pipeline result's ``frame_timestamp_s``), if still known."""
        with self._lock:
            return self._by_stamp.get(timestamp_s)

    @property
    def status(self) -> str:
        """``waiting``, ``live``, ``stalled`` (nothing for more than ``stall_timeout_s``) or ``disconnected``."""
        with self._lock:
            last, disconnected = self._latest_s, self._disconnected
        if disconnected:
            return "disconnected"
        if last is None:
            return "waiting"
        return "stalled" if self.clock() - last > self.stall_timeout_s else "live"

    def counters(self) -> dict[str, int]:
        """``received``, ``malformed``, ``stale`` and ``callback_errors`` at one instant (for a status line)."""
        with self._lock:
            return {
                "received": self.received,
                "malformed": self.malformed,
                "stale": self.stale,
                "callback_errors": self.callback_errors,
            }

    def close(self) -> None:
        """Stop receiving (idempotent); subclasses release their subscription, socket or thread."""

    def __enter__(self) -> LiveFrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
