"""Guided calibration on the network: its state as StatusMessages, and redo/skip/quit from remote screens.

Where this sits: beside :class:`~respilot.calibration.guided.GuidedCalibration` in the calibrating process.
Every :class:`~respilot.calibration.guided.GuidedEvent` is published on ``respilot/<robot>/status`` as a
:class:`~respilot.transport.messages.StatusMessage` with ``component = "calibration"``, ``status`` the event's
status (``pose``, ``holding``, ``accepted``, ``rejected``, ``skipped``, ``redo``, ``timeout``, ``done``,
``quit``) and ``message`` ``"<n>/<total> <pose_id>: <text>"`` (1-based n; ``done`` and ``quit`` carry just
the text), which :func:`parse_status_message` reads back. Remote screens and the synthetic operator
(:mod:`respilot.calibration.synthetic_stream`) follow the session from these.

Commands travel the other way on ``respilot/<robot>/calibration_command`` (:func:`calibration_command_key`)
as :class:`~respilot.transport.messages.ToggleMessage` s whose ``finger`` field holds the command (``redo``,
``skip`` or ``quit``) and ``source`` who sent it; :class:`CalibrationCommandSource` receives them and
:func:`publish_calibration_command` sends one. The status publisher blocks rather than drops under congestion,
so no prompt is lost.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from typing import Any

from respilot.calibration.guided import COMMANDS, GuidedEvent
from respilot.errors import InvalidInputError
from respilot.transport.keys import _robot_key, status_key
from respilot.transport.messages import StatusMessage, ToggleMessage, encode_message

__all__ = [
    "COMPONENT",
    "CalibrationCommandSource",
    "CalibrationStatusPublisher",
    "ParsedStatus",
    "calibration_command_key",
    "format_status_message",
    "parse_status_message",
    "publish_calibration_command",
]

COMPONENT = "calibration"
"""The ``component`` of guided calibration's StatusMessages."""

_POSE_MESSAGE = re.compile(r"^(\d+)/(\d+) (\S+): (.*)$", re.DOTALL)


def calibration_command_key(robot: str) -> str:
    """``respilot/<robot>/calibration_command``: redo/skip/quit for a guided calibration."""
    return _robot_key(robot, "calibration_command")


@dataclass(frozen=True)
class ParsedStatus:
    """A calibration StatusMessage read back: ``status``, the pose (``index`` 0-based, -1 when none), ``text``."""

    status: str
    index: int
    total: int
    pose_id: str
    text: str


def format_status_message(event: GuidedEvent, total: int) -> str:
    """The StatusMessage ``message`` of ``event``: ``"<n>/<total> <pose_id>: <text>"``, or the text alone."""
    if event.index < 0:
        return event.message
    return f"{event.index + 1}/{total} {event.pose_id}: {event.message}"


def parse_status_message(status: str, message: str) -> ParsedStatus:
    """The pose and text of a calibration StatusMessage (the inverse of :func:`format_status_message`)."""
    match = _POSE_MESSAGE.match(message)
    if match is None:
        return ParsedStatus(status, -1, 0, "", message)
    n, total, pose_id, text = match.groups()
    return ParsedStatus(status, int(n) - 1, int(total), pose_id, text)


class CalibrationStatusPublisher:
    """Publishes guided-calibration events on ``respilot/<robot>/status`` (``t_s`` is ``time.time()``)."""

    def __init__(self, session: Any, robot: str, total: int) -> None:
        import zenoh

        self.key_expr = status_key(robot)
        self.total = int(total)
        self.sent = 0
        self.publisher = session.declare_publisher(self.key_expr, congestion_control=zenoh.CongestionControl.BLOCK, express=True)

    def wait_for_listeners(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a subscriber (a remote screen, a synthetic operator); whether one came."""
        deadline = time.monotonic() + timeout_s
        while not self.publisher.matching_status.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True

    def publish(self, event: GuidedEvent) -> None:
        message = StatusMessage(
            t_s=time.time(), component=COMPONENT, status=event.status, message=format_status_message(event, self.total)
        )
        self.publisher.put(encode_message(message))
        self.sent += 1

    def close(self) -> None:
        if self.publisher is not None:
            self.publisher.undeclare()
            self.publisher = None


class CalibrationCommandSource:
    """Commands received on ``respilot/<robot>/calibration_command`` (a toggle source on that key that accepts
    only :data:`~respilot.calibration.guided.COMMANDS`); unknown or malformed ones are counted (``malformed``,
    ``last_error``), never raised into Zenoh's thread."""

    def __init__(self, session: Any, robot: str) -> None:
        from respilot.transport.sources import ZenohToggleSource

        self.key_expr = calibration_command_key(robot)
        self._toggles = ZenohToggleSource(session, robot, key_expr=self.key_expr, accept=COMMANDS)

    @property
    def malformed(self) -> int:
        return self._toggles.malformed

    @property
    def last_error(self) -> str:
        return self._toggles.last_error

    def poll_commands(self) -> list[str]:
        """The commands received since the last call, oldest first."""
        return [event.finger for event in self._toggles.poll(math.inf)]

    def close(self) -> None:
        self._toggles.close()


def publish_calibration_command(session: Any, robot: str, command: str, *, source: str = "remote") -> None:
    """Send ``command`` (``redo``, ``skip``, ``quit``) to a guided calibration on ``robot``."""
    if command not in COMMANDS:
        raise InvalidInputError(f"unknown calibration command {command!r}; known: {', '.join(COMMANDS)}")
    payload = encode_message(ToggleMessage(t_s=time.time(), finger=command, source=source))
    session.put(calibration_command_key(robot), payload)
