"""Open-loop response of a batch of transfer functions to a sampled, held input.

The input is held between samples (the motor driver holds each PWM duty for a period), so the
zero-order-hold discretisation is exact: ``x[k+1] = Ad x[k] + Bd u[k]``, ``y[k] = C x[k]``.
Batch-first like the rest of the engine: identification scores a whole population of
candidate models per call.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ._closed_loop import SimulationError
from ._lti import tf_realisation, zoh

FloatArray = NDArray[np.float64]

__all__ = ["simulate_open_loop"]


@njit(cache=True)
def _recursion(Ad: FloatArray, Bd: FloatArray, C: FloatArray, u: FloatArray) -> FloatArray:
    N, n, _ = Ad.shape
    T = u.shape[1]
    y = np.empty((N, T))
    x = np.zeros(n)
    xn = np.zeros(n)
    for i in range(N):
        x[:] = 0.0
        ui = u[i if u.shape[0] > 1 else 0]
        for k in range(T):
            acc = 0.0
            for a in range(n):
                acc += C[i, a] * x[a]
            y[i, k] = acc
            for a in range(n):
                s = Bd[i, a] * ui[k]
                for b in range(n):
                    s += Ad[i, a, b] * x[b]
                xn[a] = s
            x[:] = xn
    return y


def simulate_open_loop(num: ArrayLike, den: ArrayLike, u: ArrayLike, dt: float) -> FloatArray:
    """Output of ``num(s)/den(s)`` from rest for the held input ``u``, exact at the samples.

    Parameters
    ----------
    num, den : array_like (m,) / (n+1,) or batched (N, m) / (N, n+1)
        Coefficients, highest power first; strictly proper.
    u : array_like (T,) or (N, T)
        Input samples (e.g. motor voltage in V), each held for ``dt``.
    dt : float
        Sample period in s.

    Returns
    -------
    ndarray (N, T)
        ``y[:, k]`` at ``t = k dt`` (``y[:, 0] = 0``: the system starts at rest).

    Examples
    --------
    >>> y = simulate_open_loop([1.0], [1.0, 1.0], [1.0] * 4, 0.5)   # 1/(s+1), unit step
    >>> [round(float(v), 6) for v in y[0]]
    [0.0, 0.393469, 0.632121, 0.77687]
    """
    dt = check_period(dt, SimulationError, "time step dt")
    d = np.atleast_2d(np.asarray(den, dtype=float))
    b = np.atleast_2d(np.asarray(num, dtype=float))
    N = max(d.shape[0], b.shape[0])
    d = np.broadcast_to(d, (N, d.shape[1]))
    b = np.broadcast_to(b, (N, b.shape[1]))
    if np.any(d[:, 0] == 0):
        raise ValueError("leading denominator coefficient must be non-zero")
    uu = np.atleast_2d(np.asarray(u, dtype=float))
    if uu.shape[0] not in (1, N):
        raise ValueError(f"input has {uu.shape[0]} rows for {N} systems")
    A, B, C = tf_realisation(b, d)
    Ad, Bd = zoh(A, B, float(dt))
    return np.asarray(_recursion(Ad, Bd, np.ascontiguousarray(C), np.ascontiguousarray(uu)))
