"""Compiled (numba) per-sample arithmetic of every controller: the one implementation.

The controllers' ``step`` methods (any batch shape) and the compiled sampled loop
(:mod:`imrac.sim._compiled`) both call these functions, so what the simulator runs and what
the real-time loop runs is the same code.

Layouts (float64 vectors):

PID / PD (code 0): ``P = [kp, ki, kd, dt, tf, umax]`` (``umax = inf``: no anti-windup limit),
``S = [integral, prev_error, derivative]``.

MIT 2023 (code 1): ``P = [dt, tf, umax, n_m, rate_K, rate_L, <options>, Ad_m, Bd_m, C_m]``,
``S = [K, Lambda, integral, prev_error, derivative, theta_m, x_m...]``.

MIT 2019 (code 2): ``P = [dt, tf, umax, n_m, rate_p, rate_i, rate_d, <options>, b, Ad_m, Bd_m,
C_m, Ad_s, Bd_s]`` (the sensitivity filter has 4 states),
``S = [Kp, Ki, Kd, integral, prev_error, derivative, theta_m, x_m..., x_s(4)]``.

``<options>`` (``7 + 3 * n_gains`` values): ``[normalised, nu, leakage, dead_zone, freeze,
has_lower, has_upper, lower(n_gains), upper(n_gains), g0(n_gains)]`` — see
:class:`imrac.adaptive.AdaptiveOptions`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._numba import njit

FloatArray = NDArray[np.float64]

PID_CODE, MIT2023_CODE, MIT2019_CODE = 0, 1, 2
N_OPT_FIXED = 7  # normalised, nu, leakage, dead_zone, freeze, has_lower, has_upper

__all__ = [
    "MIT2019_CODE",
    "MIT2023_CODE",
    "N_OPT_FIXED",
    "PID_CODE",
    "controller_step",
    "controller_step_batch",
    "pid_core",
    "pid_core_batch",
]


# Speed (the campaigns run billions of these steps; docs/performance.md):
# - error_model="numpy": a division by zero gives inf/nan instead of raising, so numba drops the
#   per-division zero checks (27 % faster MIT steps).  Every divisor here is positive by
#   construction (dt, tf + dt, 1 + ν|φ|²).
# - State and parameters are addressed by offset into ``S`` and ``P``, never sliced, and the
#   helpers are inlined at numba-IR level (inline="always"): a slice, or a call that passes an
#   array, costs atomic reference-count updates that took ~3/4 of an MIT step (150 → 38 ns).
#   ``controller_step`` itself stays an ordinary call: inlining it into every loop tripled the
#   compile time for a few ns.
@njit(cache=True, error_model="numpy", inline="always")
def _sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy", inline="always")
def pid_core(
    kp: float, ki: float, kd: float, s: FloatArray, o: int, e: float, dt: float, tf: float,
    umax: float,
) -> float:  # fmt: skip
    """One sample of the parallel PID; state ``s[o:o+3] = [integral, prev_error, derivative]``.

    The state is addressed by offset, not by a slice: a slice is a new array whose reference
    count numba updates atomically, several times the cost of the arithmetic here.

    Backward-Euler integral, backward-Euler filtered derivative ``s/(tf s + 1)``, and
    conditional-integration anti-windup: while ``|u| > umax`` and the error pushes further out
    (and ``ki != 0``) the integral is held.
    """
    d = (tf * s[o + 2] + (e - s[o + 1])) / (tf + dt)
    integral = s[o] + e * dt
    u = kp * e + ki * integral + kd * d
    if abs(u) > umax and _sign(u) == _sign(e) and ki != 0.0:
        integral = s[o]
        u = kp * e + ki * integral + kd * d
    s[o] = integral
    s[o + 1] = e
    s[o + 2] = d
    return float(u)


@njit(cache=True, error_model="numpy")
def pid_core_batch(
    kp: FloatArray, ki: FloatArray, kd: FloatArray, s: FloatArray, e: FloatArray,
    dt: float, tf: float, umax: float,
) -> FloatArray:  # fmt: skip
    """:func:`pid_core` over flat arrays (``s`` (n, 3), updated in place)."""
    n = e.size
    u = np.empty(n)
    flat = s.reshape(-1)  # s is C-contiguous (n, 3): row i starts at 3 i
    for i in range(n):
        u[i] = pid_core(kp[i], ki[i], kd[i], flat, 3 * i, e[i], dt, tf, umax)
    return u


# The reference model and the sensitivity filter live in the parameter row ``P`` from offset
# ``m``: ``Ad`` (n × n, row-major), ``Bd`` (n), then (reference model only) ``C`` (n).  Their
# states live in ``S`` from offset ``o``.
@njit(cache=True, error_model="numpy", inline="always")
def _filter_out(P: FloatArray, c: int, S: FloatArray, o: int, n: int) -> float:
    acc = 0.0
    for i in range(n):
        acc += P[c + i] * S[o + i]
    return acc


@njit(cache=True, error_model="numpy", inline="always")
def _filter_advance(P: FloatArray, m: int, S: FloatArray, o: int, n: int, u: float) -> None:
    # Orders up to 4 (all the papers' models) without a heap temporary: this runs once per
    # member per period inside the compiled loop.
    b = m + n * n
    if n <= 4:
        t0 = t1 = t2 = t3 = 0.0
        for i in range(n):
            acc = u * P[b + i]
            for j in range(n):
                acc += P[m + i * n + j] * S[o + j]
            if i == 0:
                t0 = acc
            elif i == 1:
                t1 = acc
            elif i == 2:
                t2 = acc
            else:
                t3 = acc
        if n > 0:
            S[o] = t0
        if n > 1:
            S[o + 1] = t1
        if n > 2:
            S[o + 2] = t2
        if n > 3:
            S[o + 3] = t3
        return
    tmp = np.empty(n)
    for i in range(n):
        acc = u * P[b + i]
        for j in range(n):
            acc += P[m + i * n + j] * S[o + j]
        tmp[i] = acc
    for i in range(n):
        S[o + i] = tmp[i]


@njit(cache=True, error_model="numpy", inline="always")
def _robust(
    S: FloatArray, ng: int, d0: float, d1: float, d2: float, err: float, phi2: float, u: float,
    P: FloatArray, op: int, umax: float, dt: float,
) -> None:  # fmt: skip
    # Gains are S[0:ng]; the options P[op:op + N_OPT_FIXED + 3 ng].
    normalised, nu, leakage, dead_zone, freeze = P[op], P[op + 1], P[op + 2], P[op + 3], P[op + 4]
    has_lower, has_upper = P[op + 5], P[op + 6]
    scale = 1.0 / (1.0 + nu * phi2) if normalised != 0.0 else 1.0
    active = True
    if dead_zone > 0.0 and abs(err) < dead_zone:
        active = False
    if freeze != 0.0 and abs(u) > umax:
        active = False
    lo = op + N_OPT_FIXED
    for j in range(ng):
        old = S[j]
        dj = d0 if j == 0 else (d1 if j == 1 else d2)
        g = old + (dj * scale if active else 0.0)
        if leakage > 0.0:
            g = g - leakage * dt * (old - P[lo + 2 * ng + j])
        if has_lower != 0.0 and g < P[lo + j]:
            g = P[lo + j]
        if has_upper != 0.0 and g > P[lo + ng + j]:
            g = P[lo + ng + j]
        S[j] = g


@njit(cache=True, error_model="numpy", inline="always")
def _mit2023(P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    dt, tf, umax = P[0], P[1], P[2]
    nm = int(P[3])
    rate_k, rate_lam = P[4], P[5]
    op = 6
    m0 = op + N_OPT_FIXED + 3 * 2
    theta_m = _filter_out(P, m0 + nm * nm + nm, S, 6, nm)
    err = y - theta_m
    e = r - y
    k, lam = S[0], S[1]
    u = pid_core(k, 0.0, k * lam, S, 2, e, dt, tf, umax)
    reg = theta_m * err
    _robust(
        S, 2, -rate_k * dt * reg, -rate_lam * dt * reg, 0.0, err, theta_m * theta_m, u,
        P, op, umax, dt,
    )  # fmt: skip
    S[5] = theta_m
    _filter_advance(P, m0, S, 6, nm, r)
    return u


@njit(cache=True, error_model="numpy", inline="always")
def _mit2019(P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    dt, tf, umax = P[0], P[1], P[2]
    nm = int(P[3])
    op = 7
    b = P[op + N_OPT_FIXED + 9]
    m0 = op + N_OPT_FIXED + 10
    s0 = m0 + nm * nm + 2 * nm
    xo = 7 + nm  # sensitivity filter state offset (4 states)
    theta_m = _filter_out(P, m0 + nm * nm + nm, S, 7, nm)
    err = y - theta_m
    e = r - y
    u = pid_core(S[0], S[1], S[2], S, 3, e, dt, tf, umax)
    p_kp = b * S[xo + 1]  # dtheta/dKp = b s/Dm e   -> z'
    p_ki = b * S[xo]  # dtheta/dKi = b /Dm e    -> z
    p_kd = b * S[xo + 2]  # dtheta/dKd = b s^2/Dm e -> z''
    phi2 = p_kp * p_kp + p_ki * p_ki + p_kd * p_kd
    _robust(
        S, 3, -P[4] * dt * err * p_kp, -P[5] * dt * err * p_ki, -P[6] * dt * err * p_kd, err,
        phi2, u, P, op, umax, dt,
    )  # fmt: skip
    S[6] = theta_m
    _filter_advance(P, m0, S, 7, nm, r)
    _filter_advance(P, s0, S, xo, 4, e)
    return u


@njit(cache=True, error_model="numpy")
def controller_step(code: int, P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    """One sample of controller ``code`` with parameters ``P``; state ``S`` updated in place."""
    if code == PID_CODE:
        return pid_core(P[0], P[1], P[2], S, 0, r - y, P[3], P[4], P[5])
    if code == MIT2023_CODE:
        return _mit2023(P, S, r, y)
    return _mit2019(P, S, r, y)


@njit(cache=True, error_model="numpy")
def controller_step_batch(
    code: int, P: FloatArray, S: FloatArray, r: FloatArray, y: FloatArray
) -> FloatArray:
    """:func:`controller_step` for every row of ``S`` (n, n_state), same parameters."""
    n = r.size
    u = np.empty(n)
    for i in range(n):
        u[i] = controller_step(code, P, S[i], r[i], y[i])
    return u
