"""Fingertip-constraint toggles: foot-pedal or key presses in, the constrained set R_c out.

The operator taps a foot pedal (one per finger: index, middle, ring) to add or remove that finger's
fingertip vector from R_c. Events and R_c: :mod:`respilot.io.toggle_events`; the live sources (keys in a
terminal, a Linux input device): :mod:`respilot.io.devices`. This module is their common face.
"""

from respilot.io.devices import (
    DEFAULT_PEDAL_KEY_CODES,
    DEFAULT_TERMINAL_KEYS,
    EV_KEY,
    EVIOCGRAB,
    EVIOCSCLOCKID,
    INPUT_EVENT,
    KEY_AUTOREPEAT,
    KEY_PRESS,
    KEY_RELEASE,
    PEDAL_NAME_HINTS,
    EvdevToggles,
    InputDeviceError,
    TerminalToggles,
    find_pedal_devices,
)
from respilot.io.toggle_events import DEFAULT_FINGERS, ConstraintToggles, ScriptedToggles, ToggleEvent, ToggleSource

__all__ = [
    "DEFAULT_FINGERS",
    "DEFAULT_PEDAL_KEY_CODES",
    "DEFAULT_TERMINAL_KEYS",
    "EVIOCGRAB",
    "EVIOCSCLOCKID",
    "EV_KEY",
    "INPUT_EVENT",
    "KEY_AUTOREPEAT",
    "KEY_PRESS",
    "KEY_RELEASE",
    "PEDAL_NAME_HINTS",
    "ConstraintToggles",
    "EvdevToggles",
    "InputDeviceError",
    "ScriptedToggles",
    "TerminalToggles",
    "ToggleEvent",
    "ToggleSource",
    "find_pedal_devices",
]
