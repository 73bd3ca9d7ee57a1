"""Input-to-CAN latency: a percentile window and the session's summary.

A latency is the time from the ``header.stamp`` of the /vehicle/imu sample a
command was computed from to the moment its frames were handed to the CAN bus.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = ['LatencySummary', 'LatencyStats']


@dataclass(frozen=True, slots=True)
class LatencySummary:
    """Percentiles of a set of latencies.

    Attributes
    ----------
    count : int
        Number of samples.
    p50, p99, maximum : float
        Median, 99th percentile and largest latency [s] (nan when empty).
    """

    count: int
    p50: float
    p99: float
    maximum: float

    def text(self) -> str:
        """``'p50 1.23 ms, p99 4.56 ms, max 7.89 ms over 1000 commands'``."""
        if self.count == 0:
            return 'no commands'
        return (f'p50 {self.p50 * 1e3:.2f} ms, p99 {self.p99 * 1e3:.2f} ms, '
                f'max {self.maximum * 1e3:.2f} ms over {self.count} commands')


def _summary(values: np.ndarray) -> LatencySummary:
    if values.size == 0:
        return LatencySummary(0, math.nan, math.nan, math.nan)
    p50, p99 = np.percentile(values, [50.0, 99.0])
    return LatencySummary(int(values.size), float(p50), float(p99), float(values.max()))


class LatencyStats:
    """A ring buffer of the latest ``window`` latencies plus every latency of the session.

    Parameters
    ----------
    window : int > 0
        Number of samples of the moving percentiles.

    Examples
    --------
    >>> stats = LatencyStats(3)
    >>> for x in (0.001, 0.002, 0.003, 0.010):
    ...     stats.add(x)
    >>> stats.window().maximum, stats.window().count, stats.total().count
    (0.01, 3, 4)
    """

    def __init__(self, window: int) -> None:
        if window <= 0:
            raise ValueError(f'latency window = {window}, must be > 0')
        self._ring = np.zeros(window)
        self._n = 0
        self._all: list[float] = []
        self.rejected = 0

    def add(self, latency: float) -> None:
        """Add one latency [s]; a non-finite one is counted in ``rejected`` and dropped."""
        if not math.isfinite(latency):
            self.rejected += 1
            return
        self._ring[self._n % self._ring.size] = latency
        self._n += 1
        self._all.append(latency)

    def window(self) -> LatencySummary:
        """Percentiles over the latest ``window`` samples."""
        return _summary(self._ring[:min(self._n, self._ring.size)])

    def total(self) -> LatencySummary:
        """Percentiles over the whole session."""
        return _summary(np.asarray(self._all))
