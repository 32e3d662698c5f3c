"""The exceptions respilot raises.

Every error derives from :class:`RespilotError`, so a caller can catch one type. Each subclass also
derives from the closest built-in (``ValueError``, ``KeyError``, ...) and carries the offending value
in its message, and where a name was not found, the names that would have been valid.
"""

from __future__ import annotations

from collections.abc import Iterable


class RespilotError(Exception):
    """Root of every respilot exception."""


class InvalidInputError(RespilotError, ValueError):
    """Operator data (glove angles, keypoints, a recording) that cannot be used as given."""


class HumanRangeError(InvalidInputError):
    """A glove angle far outside the human range of motion (a glitch, wrong units or wrong channel)."""


class UnknownNameError(RespilotError, KeyError):
    """A joint, frame, keypoint, finger, hand, preset or method name that does not exist."""

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = tuple(known)
        super().__init__(f"unknown {kind} {name!r}; known: {', '.join(self.known) or '(none)'}")

    def __str__(self) -> str:  # KeyError would repr() the message otherwise
        return str(self.args[0])


class ModelError(RespilotError, ValueError):
    """A robot model file (URDF) that does not provide what the hand description needs."""


class HandDescriptionError(RespilotError, ValueError):
    """A malformed or inconsistent hand description (YAML)."""


class ConfigError(RespilotError, ValueError):
    """A malformed retargeter preset or option."""


class MissingInputError(InvalidInputError):
    """A retargeter needs a part of the HandFrame (angles or keypoints) that the frame does not carry."""


class CalibrationError(RespilotError, ValueError):
    """A calibration file or recording that cannot be used: another robot, a newer schema, corrupt data."""


class SimulationError(RespilotError, RuntimeError):
    """A simulation that cannot go on: a model that does not compile, an unknown scene, physics gone unstable."""


class RunStopped(RespilotError, RuntimeError):
    """Raised by a command sink or frame source to end a control loop early (what was recorded is kept)."""
