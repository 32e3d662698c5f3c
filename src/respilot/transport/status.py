"""Status changes of a live run, told as they happen: on ``respilot/<robot>/status``, on the terminal, in a recording.

Where this sits: beside the command sinks of a live run (``respilot teleop --source ...``). Each control tick
:class:`StatusMonitor` looks at two things and reports only when one changes:

* the frame source's ``status`` (``waiting``, ``live``, ``stalled``, ``disconnected``; component
  ``frame_source``), with why when it has a reason (the newest decoding error, the disconnect reason);
* the command's status (``converged``, ``stale`` while the input has stopped and the command is held,
  ``held``, ``infeasible``, ...; component ``command``), with its message.

With a pinch-intent stage (``--method resgp_intent``) it is also the loop's ``on_result`` callback and reports
each finger's engagement and release (component ``intent``, status ``<finger> engaged``, ``<finger> released``
or ``<finger> held open``, the message saying by what and the tip gap: ``intent 12 mm``, ``pedal 30 mm``);
without one, results add nothing.

So a glove that disconnects mid-run shows up at once as ``frame_source: stalled`` (or ``disconnected``) and,
after the controller's stale timeout, ``command: stale``, while the last safe command is held; both go to
every listener given (a :class:`~respilot.transport.sinks.ZenohStatusPublisher`, a printer, a recorder).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from respilot.pipeline.controller import Command

__all__ = ["INTENT_COMPONENT", "StatusListener", "StatusMonitor", "intent_change", "print_status"]

StatusListener = Callable[[str, str, str], None]
"""Called with ``(component, status, message)`` on each change."""

INTENT_COMPONENT = "intent"
"""The component of the pinch intent's engagement and release."""


def print_status(stream: Any = None) -> StatusListener:
    """A listener that prints each change as one line (to ``stream``, default stderr)."""
    import sys

    out = sys.stderr if stream is None else stream

    def listener(component: str, status: str, message: str) -> None:
        print(f"[{time.strftime('%H:%M:%S')}] {component}: {status}" + (f" ({message})" if message else ""), file=out, flush=True)

    return listener


def intent_change(finger: str, state: str, gap_m: float | None = None) -> tuple[str, str]:
    """The ``(status, message)`` told when ``finger``'s pinch-intent state becomes ``state`` (``free``, ``intent``,
    ``pedal``, ``held_open``), with the operator's thumb-to-fingertip distance ``gap_m`` [m] when known."""
    gap = "" if gap_m is None else f" {1e3 * gap_m:.0f} mm"
    if state == "intent":
        return f"{finger} engaged", f"intent{gap}"
    if state == "pedal":
        return f"{finger} engaged", f"pedal{gap}"
    if state == "held_open":
        return f"{finger} held open", f"pedal{gap}"
    return f"{finger} released", ""


class StatusMonitor:
    """A command sink (``write``/``close``) that reports status changes of the source and the command, and a
    ``LoopRunner`` ``on_result`` callback (:meth:`on_result`) that reports the pinch intent's changes per finger.

    Args:
        source: the frame source (anything with a ``status`` attribute; ``last_error`` and
            ``disconnect_reason`` are read when present).
        listeners: where changes go; a listener that raises is dropped from this run (counted in ``errors``).
        repeat: listeners that are also told the current status of every component every ``repeat_period_s``
            (the network: a screen or a pedal box that joins late learns the state within that time; for the
            intent, each finger whose state has been told).
        repeat_period_s: how often ``repeat`` hears the current status [s, wall clock].
    """

    def __init__(
        self,
        source: Any,
        listeners: Sequence[StatusListener],
        *,
        repeat: Sequence[StatusListener] = (),
        repeat_period_s: float = 1.0,
    ) -> None:
        self.source = source
        self.listeners = list(listeners)
        self.repeat = list(repeat)
        self.repeat_period_s = float(repeat_period_s)
        self.errors = 0
        self.changes: list[tuple[float, str, str, str]] = []
        self._last: dict[str, tuple[str, str, str]] = {}  # key -> (component, status, message)
        self._intent: dict[str, str] = {}  # finger -> its last pinch-intent state
        self._repeated_at = time.monotonic()

    def _tell(self, component: str, status: str, message: str, key: str | None = None) -> None:
        key = component if key is None else key
        if key in self._last and self._last[key][1] == status:
            return
        self._report(key, component, status, message)

    def _report(self, key: str, component: str, status: str, message: str) -> None:
        self._last[key] = (component, status, message)
        self.changes.append((time.time(), component, status, message))
        self._call(self.listeners, component, status, message)

    def _call(self, listeners: list[StatusListener], component: str, status: str, message: str) -> None:
        for listener in list(listeners):
            try:
                listener(component, status, message)
            except Exception:
                self.errors += 1
                listeners.remove(listener)

    def _repeat_due(self) -> None:
        now = time.monotonic()
        if not self.repeat or now - self._repeated_at < self.repeat_period_s:
            return
        self._repeated_at = now
        for component, status, message in list(self._last.values()):
            self._call(self.repeat, component, status, message)

    def check_source(self) -> None:
        """Report the frame source's status if it changed."""
        status = str(getattr(self.source, "status", "live"))
        reason = ""
        if status == "disconnected":
            reason = str(getattr(self.source, "disconnect_reason", ""))
        elif status == "stalled":
            timeout = getattr(self.source, "stall_timeout_s", None)
            reason = f"no frame for more than {timeout:g} s" if timeout is not None else ""
        last_error = str(getattr(self.source, "last_error", ""))
        if status in ("stalled", "disconnected") and last_error:
            reason = f"{reason}; last bad message: {last_error}" if reason else f"last bad message: {last_error}"
        self._tell("frame_source", status, reason)

    def on_result(self, result: Any) -> None:
        """Report each finger whose pinch-intent state changed with this pipeline result (its ``intent_states``
        and ``intent_gaps_m``; a result without them, no intent stage, reports nothing). Every finger starts free:
        one that stays free is never told."""
        states = getattr(result, "intent_states", ())
        if not states:
            return
        gaps = dict(getattr(result, "intent_gaps_m", ()))
        for finger, state in states:
            if self._intent.get(finger, "free") == state:
                continue
            self._intent[finger] = state
            self._report(f"{INTENT_COMPONENT}:{finger}", INTENT_COMPONENT, *intent_change(finger, state, gaps.get(finger)))

    def write(self, command: Command) -> None:
        self.check_source()
        self._tell("command", str(command.status), command.message if str(command.status) != "converged" else "")
        self._repeat_due()

    def close(self) -> None:
        self.check_source()
