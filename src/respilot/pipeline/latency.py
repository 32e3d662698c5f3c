"""A latency histogram: percentiles of millions of samples in constant memory (ticks, frame times)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["LatencyHistogram"]


class LatencyHistogram:
    """Counts of non-negative durations [ms] in bins of ``resolution_ms`` up to ``max_ms`` (and beyond, in one bin).

    Percentiles are exact to one bin; the maximum is exact.
    """

    def __init__(self, *, resolution_ms: float = 0.01, max_ms: float = 1000.0) -> None:
        self.resolution_ms = float(resolution_ms)
        self._counts = np.zeros(int(np.ceil(max_ms / resolution_ms)) + 1, dtype=np.int64)
        self.count = 0
        self.max_ms = 0.0
        self._sum = 0.0

    def add(self, value_ms: float) -> None:
        value = max(float(value_ms), 0.0)
        self._counts[min(int(value / self.resolution_ms), len(self._counts) - 1)] += 1
        self.count += 1
        self._sum += value
        if value > self.max_ms:
            self.max_ms = value

    def add_many(self, values_ms: NDArray[np.float64]) -> None:
        values = np.maximum(np.asarray(values_ms, dtype=np.float64), 0.0)
        if not values.size:
            return
        bins = np.minimum((values / self.resolution_ms).astype(np.int64), len(self._counts) - 1)
        np.add.at(self._counts, bins, 1)
        self.count += int(values.size)
        self._sum += float(values.sum())
        self.max_ms = max(self.max_ms, float(values.max()))

    def percentile(self, q: float) -> float:
        """The q-th (nearest-rank) percentile [ms]: the upper edge of its bin, capped at the maximum (the
        maximum itself for values beyond ``max_ms``); NaN when empty."""
        if self.count == 0:
            return float("nan")
        rank = int(np.ceil(q / 100.0 * self.count))
        index = int(np.searchsorted(np.cumsum(self._counts), max(rank, 1)))
        if index >= len(self._counts) - 1:  # the overflow bin: only the maximum is known
            return self.max_ms
        return min((index + 1) * self.resolution_ms, self.max_ms)

    @property
    def mean_ms(self) -> float:
        return self._sum / self.count if self.count else float("nan")

    def summary(self) -> dict[str, float | int]:
        """``{"median_ms", "p99_ms", "max_ms", "mean_ms", "n"}``."""
        return {
            "median_ms": self.percentile(50),
            "p99_ms": self.percentile(99),
            "max_ms": self.max_ms,
            "mean_ms": self.mean_ms,
            "n": self.count,
        }
