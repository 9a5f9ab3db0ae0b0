"""Statistics kept sample by sample in constant memory, for runs of any length.

A 30-minute session at 1 kHz is 1.8 million periods; the real-time loop must neither keep
them all (memory that grows with the run) nor stop to sort them.  :class:`RunningTracking`
keeps the sums ME, AE and RMS need; :class:`RunningPercentiles` a fixed histogram.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._tracking import TrackingMetrics

FloatArray = NDArray[np.float64]

__all__ = ["RunningPercentiles", "RunningTracking"]


class RunningTracking:
    """ME, AE and RMS of ``n_signals`` error signals, accumulated one sample at a time.

    The same statistics as :func:`~imrac.metrics.tracking_metrics` over the samples seen
    (sums instead of a stored history: equal up to floating-point rounding), in O(1) memory.
    A signal with any non-finite sample is not stable (its statistics are NaN).

    Examples
    --------
    >>> r = RunningTracking(2)
    >>> r.update([3.0, 1.0]); r.update([-4.0, 1.0])
    >>> m = r.metrics()
    >>> m.me.tolist(), m.ae.tolist(), m.rms.tolist()
    ([4.0, 1.0], [3.5, 1.0], [3.5355339059327378, 1.0])
    """

    def __init__(self, n_signals: int) -> None:
        if n_signals < 1:
            raise ValueError(f"n_signals must be at least 1, got {n_signals}")
        self.n = 0
        self._abs = np.zeros(n_signals)
        self._sq = np.zeros(n_signals)
        self._max = np.zeros(n_signals)
        self._finite = np.ones(n_signals, dtype=np.bool_)

    def update(self, error: ArrayLike) -> None:
        """Add one sample of every signal."""
        e = np.asarray(error, dtype=np.float64)
        with np.errstate(over="ignore", invalid="ignore"):
            a = np.abs(e)
            self._finite &= np.isfinite(e)
            self._abs += a
            self._sq += e * e
            np.fmax(self._max, a, out=self._max)
        self.n += 1

    def metrics(self, signals: ArrayLike | None = None) -> TrackingMetrics:
        """Statistics per signal, or pooled over the ``signals`` indices given (0-d).

        Raises
        ------
        ValueError
            No sample yet (as :func:`~imrac.metrics.tracking_metrics` for an empty series).
        """
        if self.n == 0:
            raise ValueError("no sample yet")
        n: int
        s_abs: FloatArray | np.float64
        s_sq: FloatArray | np.float64
        mx: FloatArray | np.float64
        ok: NDArray[np.bool_] | np.bool_
        if signals is None:
            n, s_abs, s_sq, mx, ok = self.n, self._abs, self._sq, self._max, self._finite
        else:
            idx = np.asarray(signals, dtype=np.intp)
            n = self.n * idx.size
            s_abs, s_sq = self._abs[idx].sum(), self._sq[idx].sum()
            mx, ok = self._max[idx].max(), self._finite[idx].all()
        with np.errstate(over="ignore", invalid="ignore"):
            stats = (mx, s_abs / n, np.sqrt(s_sq / n))
        me, ae, rms = (np.asarray(np.where(ok, v, np.nan), dtype=np.float64) for v in stats)
        return TrackingMetrics(me=me, ae=ae, rms=rms, stable=np.asarray(ok, dtype=np.bool_))


class RunningPercentiles:
    """Percentiles of a non-negative quantity from a fixed histogram (O(1) memory).

    Values are counted in bins of ``resolution`` up to ``limit``; beyond it one overflow bin
    (the exact maximum is kept). A percentile is the upper edge of the bin it falls in, so
    it is exact to ``resolution`` below ``limit``.

    Parameters
    ----------
    resolution : float
        Bin width (1 µs for period errors in µs).
    limit : float
        Upper end of the binned range; larger values fall in the overflow bin.

    Examples
    --------
    >>> p = RunningPercentiles(resolution=1.0, limit=1000.0)
    >>> for v in range(1, 101):
    ...     p.add(float(v))
    >>> p.percentile(50), p.percentile(99), p.max
    (50.0, 99.0, 100.0)
    """

    def __init__(self, resolution: float = 1.0, limit: float = 100_000.0) -> None:
        if not (math.isfinite(resolution) and resolution > 0):
            raise ValueError(f"resolution must be positive, got {resolution!r}")
        if not (math.isfinite(limit) and limit > resolution):
            raise ValueError(f"limit must exceed the resolution, got {limit!r}")
        self.resolution = float(resolution)
        self.limit = float(limit)
        nbins = math.ceil(limit / resolution)
        # Touched at once (ones then zero): the histogram's memory is taken before the run,
        # not page by page during it.
        self._counts = np.ones(nbins + 1, dtype=np.int64)
        self._counts[:] = 0
        self.n = 0
        self.max = float("nan")

    def add(self, value: float) -> None:
        """Count one value (NaN and negatives are not expected and are refused)."""
        if not value >= 0.0:
            raise ValueError(f"RunningPercentiles counts non-negative values, got {value!r}")
        if value < self.limit:
            # Bin i holds ((i-1) r, i r]; a value of 0 is bin 0.
            i = math.ceil(value / self.resolution)
        else:
            i = len(self._counts) - 1
        self._counts[i] += 1
        self.n += 1
        self.max = value if not self.max >= value else self.max

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile (0-100): the upper edge of its bin, or :attr:`max` if it
        falls in the overflow bin or the top bin; NaN when nothing was counted."""
        if not 0 <= q <= 100:
            raise ValueError(f"q must be in [0, 100], got {q!r}")
        if self.n == 0:
            return float("nan")
        rank = max(1, math.ceil(q / 100 * self.n))
        i = int(np.searchsorted(np.cumsum(self._counts), rank))
        if i >= len(self._counts) - 1:
            return self.max
        return min(i * self.resolution, self.max)
