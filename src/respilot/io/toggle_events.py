"""Toggle events and the constrained set R_c: what every toggle source produces and how it is folded.

A :class:`ToggleSource` turns presses into :class:`ToggleEvent` s; :class:`ConstraintToggles` folds them into
the current set R_c, which the pipeline reads every frame. :class:`ScriptedToggles` replays a fixed list
(tests, replays); the live sources (keys, a foot pedal) are in :mod:`respilot.io.devices`.

Clocks: a scripted source's times are those of its script, and the control loop polls it with its own
(control) clock; a live source (``live = True``) stamps events on ``time.monotonic()``'s clock, and the
loop polls it with the wall clock.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from types import TracebackType
from typing import Any, ClassVar, Protocol, runtime_checkable

from respilot.errors import InvalidInputError, UnknownNameError

__all__ = ["DEFAULT_FINGERS", "ConstraintToggles", "ScriptedToggles", "ToggleEvent", "ToggleSource"]

DEFAULT_FINGERS: tuple[str, ...] = ("index", "middle", "ring")


@dataclass(frozen=True)
class ToggleEvent:
    """One press of a toggle key or pedal."""

    timestamp_s: float  # when the key went down, on the source's clock (time.monotonic() for live sources)
    finger: str
    source: str  # "scripted", "terminal", "evdev:/dev/input/event5"


@runtime_checkable
class ToggleSource(Protocol):
    """Something that produces toggle events."""

    def poll(self, now_s: float) -> list[ToggleEvent]:
        """The events that happened up to ``now_s``, oldest first; each is returned once."""
        ...

    def close(self) -> None:
        """Release the source (thread, device, terminal mode); idempotent."""
        ...


def _take_due(pending: deque[ToggleEvent], now_s: float) -> list[ToggleEvent]:
    """Pop the events at the front of ``pending`` whose time has come (order of arrival is kept)."""
    due = []
    while pending and pending[0].timestamp_s <= now_s:
        due.append(pending.popleft())
    return due


class ContextManagedSource(ABC):
    """``with source:`` closes the source on exit."""

    live: ClassVar[bool] = False
    """Whether events are stamped on ``time.monotonic()``'s clock (keys, pedals) rather than a script's."""

    @abstractmethod
    def close(self) -> None:
        """Release the source."""

    def __enter__(self) -> Any:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None) -> None:
        self.close()


class ScriptedToggles(ContextManagedSource):
    """A fixed list of events (``ToggleEvent`` s or ``(timestamp_s, finger)`` pairs), sorted by time."""

    def __init__(self, events: Iterable[ToggleEvent | tuple[float, str]]) -> None:
        parsed = []
        for event in events:
            if not isinstance(event, ToggleEvent):
                try:
                    timestamp_s, finger = event
                except (TypeError, ValueError):
                    raise InvalidInputError(f"a scripted toggle must be (timestamp_s, finger), got {event!r}") from None
                event = ToggleEvent(float(timestamp_s), str(finger), "scripted")
            if not math.isfinite(event.timestamp_s):
                raise InvalidInputError(f"scripted toggle at a non-finite time: {event!r}")
            parsed.append(event)
        self._pending = deque(sorted(parsed, key=lambda e: e.timestamp_s))  # stable: ties keep their order

    @property
    def remaining(self) -> int:
        """How many events have not been returned yet."""
        return len(self._pending)

    def poll(self, now_s: float) -> list[ToggleEvent]:
        return _take_due(self._pending, now_s)

    def close(self) -> None:
        pass


class ConstraintToggles:
    """The constrained fingertip set R_c: each toggle event adds its finger if absent, removes it if present."""

    def __init__(self, fingers: Iterable[str] = DEFAULT_FINGERS, initial: Iterable[str] = ()) -> None:
        self.fingers: tuple[str, ...] = tuple(dict.fromkeys(fingers))
        initial = tuple(initial)
        for finger in initial:
            self._check(finger)
        self._initial = frozenset(initial)
        self._active = self._initial
        self._history: list[tuple[ToggleEvent, frozenset[str]]] = []

    def reset(self) -> None:
        """Back to the fingers constrained at the start, with no history."""
        self._active = self._initial
        self._history = []

    def _check(self, finger: str) -> None:
        if finger not in self.fingers:
            raise UnknownNameError("finger", finger, self.fingers)

    @property
    def active(self) -> frozenset[str]:
        """The fingers currently constrained."""
        return self._active

    @property
    def history(self) -> list[tuple[ToggleEvent, frozenset[str]]]:
        """Every toggle applied so far, with the set after it (a copy)."""
        return list(self._history)

    def apply(self, events: Iterable[ToggleEvent]) -> list[ToggleEvent]:
        """Apply ``events`` in order and return them. An unknown finger raises UnknownNameError before any
        event is applied."""
        events = list(events)
        for event in events:
            self._check(event.finger)
        for event in events:
            self._active = self._active ^ {event.finger}
            self._history.append((event, self._active))
        return events
