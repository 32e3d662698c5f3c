"""A speed-adaptive command filter (the One Euro filter of Casiez, Roussel and Vogel, CHI 2012).

An option beside the paper's exponential filter (:mod:`respilot.pipeline.filter`), in the same place of
the data path: the :class:`~respilot.pipeline.controller.Controller` ticks it at the control rate with the
latest q_c and sends what it returns. Per joint it is a first-order low-pass whose cutoff rises with the
joint's speed: ``cutoff = min_cutoff_hz + beta * |speed|`` (speed in rad/s, low-passed at
``d_cutoff_hz``). At rest the cutoff is low and the glove's noise is smoothed away; when a finger moves
fast the cutoff rises and the command follows with little lag. The exponential filter's 0.33 s time
constant (0.01 per tick at 300 Hz) is a fixed cutoff of 1 / (2 pi 0.33 s) = 0.48 Hz, whatever the speed.

It runs on the control clock: a tick spanning ``periods`` control periods advances by
``dt = periods / control_rate_hz``. Each low-pass uses the exact discretisation
``a = 1 - exp(-2 pi cutoff dt)`` (the original's ``1 / (1 + 1 / (2 pi cutoff dt))`` is its first-order
approximation; they differ by about pi cutoff dt, 1 % at 300 Hz for a 1 Hz cutoff), so a tick of k periods
at a fixed cutoff is exactly k ticks of one. The speed is that of the raw input (the latest q_c), as in
the original; the first q_c after a (re)start counts as no motion, so the command approaches the first
pose at the rest cutoff, as slowly as the exponential filter does.

The defaults are derived from the signals, not tuned on an evaluation:

- ``d_cutoff_hz = 1.0``: the original's recommendation; it averages the raw speed, which jumps each
  time a frame arrives (every third tick for a 100 Hz glove at 300 Hz), over about 0.16 s.
- ``min_cutoff_hz = 0.40`` and ``beta = 1.2`` Hz per rad/s: at rest the low-passed speed is not zero
  but noise. For white noise of RMS sigma it is about 2 pi d_cutoff sigma: a still glove with 0.5 deg
  RMS of sensor noise per frame (passing the retargeting with about unit gain) gives 0.055 rad/s RMS
  per joint, and 0.07-0.09 rad/s with a 0.5-1 deg physiological tremor on top. So the cutoff at rest
  is about 0.40 + 1.2 x 0.06 = 0.47 Hz on average, no higher than the exponential filter's 0.48 Hz:
  at rest the glove's noise band (tremor at 8-12 Hz, sensor noise up to half the frame rate) is
  attenuated about as much. At
  1 rad/s (a deliberate finger motion) the cutoff is 1.6 Hz, a lag of 1 / (2 pi 1.6 Hz) = 0.10 s on a
  ramp instead of 0.33 s, and at 5 rad/s (a quick flexion) 6.4 Hz, 25 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError

__all__ = ["OneEuroFilter", "OneEuroSettings"]


@dataclass(frozen=True)
class OneEuroSettings:
    """Attributes:
    min_cutoff_hz: the cutoff at rest [Hz] (positive).
    beta: how much the cutoff rises with speed [Hz per rad/s] (zero: a fixed cutoff of min_cutoff_hz).
    d_cutoff_hz: cutoff of the speed estimate [Hz] (positive).
    """

    min_cutoff_hz: float = 0.40
    beta: float = 1.2
    d_cutoff_hz: float = 1.0

    def __post_init__(self) -> None:
        for name in ("min_cutoff_hz", "d_cutoff_hz"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(f"one_euro {name} must be a positive frequency in Hz, got {value!r}")
        if not (isinstance(self.beta, int | float) and math.isfinite(self.beta) and self.beta >= 0):
            raise ConfigError(f"one_euro beta must be a non-negative number (Hz per rad/s), got {self.beta!r}")

    def check_rate(self, control_rate_hz: float) -> None:
        """A cutoff must lie below the Nyquist frequency of the control clock to mean anything."""
        nyquist = 0.5 * control_rate_hz
        for name in ("min_cutoff_hz", "d_cutoff_hz"):
            if getattr(self, name) >= nyquist:
                raise ConfigError(
                    f"one_euro {name} = {getattr(self, name):g} Hz must be below half the control rate ({nyquist:g} Hz)"
                )


class OneEuroFilter:
    """Per-joint One Euro filtering of joint targets, ticked at the control rate.

    Args:
        settings: cutoffs and beta.
        control_rate_hz: how often :meth:`tick` is called with ``periods = 1``.
        initial: (n,) the first q_target (as the exponential filter's: zero clipped into the limits).
    """

    def __init__(self, settings: OneEuroSettings, control_rate_hz: float, initial: NDArray[np.float64]) -> None:
        if not (math.isfinite(control_rate_hz) and control_rate_hz > 0):
            raise ConfigError(f"control_rate_hz must be positive, got {control_rate_hz}")
        settings.check_rate(control_rate_hz)
        self.settings = settings
        self.control_rate_hz = float(control_rate_hz)
        self._initial = np.array(initial, dtype=np.float64)
        self._value = self._initial.copy()
        self._speed = np.zeros_like(self._value)
        self._previous_input: NDArray[np.float64] | None = None

    @property
    def value(self) -> NDArray[np.float64]:
        """The current q_target (a copy)."""
        return self._value.copy()

    @property
    def speed_rad_s(self) -> NDArray[np.float64]:
        """The low-passed speed estimate per joint [rad/s] (signed)."""
        return self._speed.copy()

    @property
    def cutoff_hz(self) -> NDArray[np.float64]:
        """The cutoff per joint the next tick would use before seeing new input [Hz]."""
        return self.settings.min_cutoff_hz + self.settings.beta * np.abs(self._speed)

    def tick(self, q_c: NDArray[np.float64], periods: float = 1.0) -> NDArray[np.float64]:
        """Advance toward ``q_c`` by ``periods`` control periods (1: one tick). Returns the new q_target."""
        if not (np.isfinite(periods) and periods >= 0.0):
            raise ConfigError(f"a filter tick spans a non-negative number of periods, got {periods}")
        q_c = np.asarray(q_c, dtype=np.float64)
        if periods == 0.0:
            return self._value.copy()
        dt_s = periods / self.control_rate_hz
        if self._previous_input is not None:
            raw_speed = (q_c - self._previous_input) / dt_s
            self._speed += _weight(self.settings.d_cutoff_hz, dt_s) * (raw_speed - self._speed)
        self._previous_input = q_c.copy()
        cutoff = self.settings.min_cutoff_hz + self.settings.beta * np.abs(self._speed)
        self._value += _weight(cutoff, dt_s) * (q_c - self._value)
        return self._value.copy()

    def hold(self) -> NDArray[np.float64]:
        """A tick that does not move (used while the input is stale)."""
        return self._value.copy()

    def override(self, value: NDArray[np.float64]) -> None:
        """Replace the current q_target (after a speed limit clipped it), keeping the speed estimate."""
        self._value = np.array(value, dtype=np.float64)

    def reset(self, value: NDArray[np.float64] | None = None) -> None:
        """Restart from ``value`` (default: the initial q_target), at rest and with no previous input."""
        self._value = (self._initial if value is None else np.asarray(value, dtype=np.float64)).copy()
        self._speed = np.zeros_like(self._value)
        self._previous_input = None


def _weight(cutoff_hz: float | NDArray[np.float64], dt_s: float) -> NDArray[np.float64]:
    """The weight of a new sample in a first-order low-pass at ``cutoff_hz`` after ``dt_s``."""
    return -np.expm1(-2.0 * np.pi * np.asarray(cutoff_hz, dtype=np.float64) * dt_s)
