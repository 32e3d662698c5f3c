"""The exponential command filter of the paper: q_target_t = a q_c + (1 - a) q_target_{t-1}.

It ticks at the control rate (300 Hz on the paper's hardware), independently of how often new q_c
arrive (90-120 Hz from a glove, less from a camera): between frames it keeps converging to the latest
q_c. ``a`` is per tick, so the filter's time constant is -1 / (rate ln(1 - a)) (0.33 s for a = 0.01 at
300 Hz); to keep that time constant at another control rate use :meth:`ExponentialFilter.for_rate`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from respilot.errors import ConfigError


class ExponentialFilter:
    """Per-tick exponential smoothing of joint targets.

    Args:
        alpha: weight of the new value per tick, in (0, 1].
        initial: (n,) q_target_0 (the paper: zero, clipped into the limits by the caller).
    """

    def __init__(self, alpha: float, initial: NDArray[np.float64]) -> None:
        if not 0.0 < alpha <= 1.0:
            raise ConfigError(f"filter alpha must be in (0, 1], got {alpha}")
        self.alpha = float(alpha)
        self._value = np.array(initial, dtype=np.float64)
        self._initial = self._value.copy()

    @classmethod
    def for_rate(
        cls, alpha_at_reference: float, reference_hz: float, rate_hz: float, initial: NDArray[np.float64]
    ) -> ExponentialFilter:
        """The filter with the same time constant as ``alpha_at_reference`` per tick at ``reference_hz``."""
        alpha = 1.0 - (1.0 - alpha_at_reference) ** (reference_hz / rate_hz)
        return cls(alpha, initial)

    @property
    def value(self) -> NDArray[np.float64]:
        """The current q_target (a copy)."""
        return self._value.copy()

    def tick(self, q_c: NDArray[np.float64], periods: float = 1.0) -> NDArray[np.float64]:
        """Advance toward ``q_c`` by one control tick, or by ``periods`` control periods (a tick that came
        early or late, in a loop that ticks when a result arrives): the weight is then
        ``1 - (1 - alpha) ** periods``, so the filter keeps its time constant in wall-clock time. Returns the
        new q_target."""
        if periods == 1.0:
            alpha = self.alpha
        elif np.isfinite(periods) and periods >= 0.0:
            alpha = 1.0 - (1.0 - self.alpha) ** periods
        else:
            raise ConfigError(f"a filter tick spans a non-negative number of periods, got {periods}")
        self._value += alpha * (q_c - self._value)
        return self._value.copy()

    def hold(self) -> NDArray[np.float64]:
        """A tick that does not move (used while the input is stale)."""
        return self._value.copy()

    def override(self, value: NDArray[np.float64]) -> None:
        """Replace the current q_target (after a speed limit clipped it); the same as ``reset(value)``."""
        self._value = np.asarray(value, dtype=np.float64).copy()

    def reset(self, value: NDArray[np.float64] | None = None) -> None:
        self._value = (self._initial if value is None else np.asarray(value, dtype=np.float64)).copy()
