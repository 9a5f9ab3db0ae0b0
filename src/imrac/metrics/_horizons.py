"""When a response or a running error statistic first reaches a value (horizons, crossings).

The papers print step metrics without their horizon; these functions answer the inverse
question: over which horizon ``T`` does a statistic of a sampled signal equal a given value.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

__all__ = ["ae_horizons", "first_reach_time", "itae_horizon"]


def _signal(time: ArrayLike, signal: ArrayLike) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(time, dtype=np.float64)
    x = np.asarray(signal, dtype=np.float64)
    if t.ndim != 1 or x.shape != t.shape or t.size < 2:
        raise ValueError(
            f"time and signal must be one-dimensional of the same length >= 2, "
            f"got shapes {t.shape} and {x.shape}"
        )
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("time must be strictly increasing")
    return t, x


def itae_horizon(time: ArrayLike, error: ArrayLike, target: float) -> float | None:
    """Horizon at which the running ITAE of ``error`` first reaches ``target``.

    The running ITAE ``∫_0^T t |e(t)| dt`` is the cumulative trapezoid rule over the samples
    (the rule of :func:`trapezoid_weights`); the horizon is interpolated linearly between
    the two samples that bracket ``target``.

    Parameters
    ----------
    time : array_like, shape (T,)
        Strictly increasing sample times in s, the step at ``t = 0``.
    error : array_like, shape (T,)
        Error samples (e.g. ``1 - y`` of a unit-step response, rad).
    target : float
        ITAE value to reach, in (unit of e)·s².

    Returns
    -------
    float or None
        The horizon ``T*`` in s; None if the ITAE never reaches ``target`` within the
        samples, or already does at the first sample.

    Examples
    --------
    >>> t = np.linspace(0.0, 2.0, 2001)
    >>> round(itae_horizon(t, np.ones_like(t), 0.5), 6)  # t²/2 = 0.5 at t = 1
    1.0
    """
    t, e = _signal(time, error)
    f = t * np.abs(e)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])
    k = np.flatnonzero(cum >= target)
    if k.size == 0 or k[0] == 0:
        return None
    i = int(k[0])
    return float(np.interp(target, cum[i - 1 : i + 1], t[i - 1 : i + 1]))


def ae_horizons(time: ArrayLike, error: ArrayLike, target: float) -> list[float]:
    """Horizons at which the average error (the running mean of ``|e|``) equals ``target``.

    The AE over the horizon ``t[n]`` is the mean of ``|e|`` over the samples ``0..n`` (as
    :attr:`StepInfo.ae` over a whole response); every crossing of ``target`` between two
    samples is interpolated linearly.

    Parameters
    ----------
    time : array_like, shape (T,)
        Strictly increasing sample times in s.
    error : array_like, shape (T,)
        Error samples.
    target : float
        AE value, in the unit of ``e``.

    Returns
    -------
    list of float
        Every horizon in s at which the running AE crosses ``target``, in time order (empty
        if it never does).

    Examples
    --------
    >>> t = np.arange(5.0)  # |e| = 0, 1, 2, 3, 4: running means 0, 0.5, 1, 1.5, 2
    >>> ae_horizons(t, t, 1.25)
    [2.5]
    """
    t, x = _signal(time, error)
    e = np.abs(x)
    ae = np.cumsum(e) / np.arange(1, e.size + 1)
    d = ae - target
    k = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1]))
    return [float(t[n] - d[n] * (t[n + 1] - t[n]) / (d[n + 1] - d[n])) for n in k]


def first_reach_time(time: ArrayLike, output: ArrayLike, level: float) -> float | None:
    """Time at which ``output`` first reaches ``level`` from below (``y >= level``).

    Parameters
    ----------
    time : array_like, shape (T,)
        Strictly increasing sample times in s.
    output : array_like, shape (T,)
        Response samples (e.g. a joint angle, rad).
    level : float
        Level to reach (e.g. the response's final value).

    Returns
    -------
    float or None
        The time in s, interpolated linearly between the samples before and at the first
        sample with ``y >= level``; ``time[0]`` if the first sample does; None if ``level``
        is not finite or is never reached.

    Examples
    --------
    >>> first_reach_time([0.0, 1.0, 2.0], [0.0, 0.5, 1.5], 1.0)
    1.5
    """
    t, y = _signal(time, output)
    yf = float(level)
    if not math.isfinite(yf):
        return None
    k = np.flatnonzero(y >= yf)
    if k.size == 0:
        return None
    n = int(k[0])
    if n == 0:
        return float(t[0])
    return float(np.interp(yf, y[n - 1 : n + 1], t[n - 1 : n + 1]))
