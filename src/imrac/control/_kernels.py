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

``<options>`` (``3 + 4 * n_gains + 4`` values): ``[normalised, nu, leakage, dead_zone, freeze,
has_lower, has_upper, lower(n_gains), upper(n_gains), g0(n_gains)]`` — see
:class:`imrac.adaptive.AdaptiveOptions`.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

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


# error_model="numpy": a division by zero gives inf/nan instead of raising, so numba drops the
# per-division zero checks (27 % faster MIT steps).  Every divisor here is positive by
# construction (dt, tf + dt, 1 + ν|φ|²).
@njit(cache=True, error_model="numpy")
def _sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, error_model="numpy")
def pid_core(
    kp: float, ki: float, kd: float, s: FloatArray, e: float, dt: float, tf: float, umax: float
) -> float:
    """One sample of the parallel PID; ``s = [integral, prev_error, derivative]`` in place.

    Backward-Euler integral, backward-Euler filtered derivative ``s/(tf s + 1)``, and
    conditional-integration anti-windup: while ``|u| > umax`` and the error pushes further out
    (and ``ki != 0``) the integral is held.
    """
    d = (tf * s[2] + (e - s[1])) / (tf + dt)
    integral = s[0] + e * dt
    u = kp * e + ki * integral + kd * d
    if abs(u) > umax and _sign(u) == _sign(e) and ki != 0.0:
        integral = s[0]
        u = kp * e + ki * integral + kd * d
    s[0] = integral
    s[1] = e
    s[2] = d
    return float(u)


@njit(cache=True, error_model="numpy")
def pid_core_batch(
    kp: FloatArray, ki: FloatArray, kd: FloatArray, s: FloatArray, e: FloatArray,
    dt: float, tf: float, umax: float,
) -> FloatArray:  # fmt: skip
    """:func:`pid_core` over flat arrays (``s`` (n, 3), updated in place)."""
    n = e.size
    u = np.empty(n)
    for i in range(n):
        u[i] = pid_core(kp[i], ki[i], kd[i], s[i], e[i], dt, tf, umax)
    return u


@njit(cache=True, error_model="numpy")
def _filter_out(C: FloatArray, x: FloatArray) -> float:
    acc = 0.0
    for i in range(x.size):
        acc += C[i] * x[i]
    return acc


@njit(cache=True, error_model="numpy")
def _filter_advance(Ad: FloatArray, Bd: FloatArray, x: FloatArray, u: float) -> None:
    # Orders up to 4 (all the papers' models) without a heap temporary: this runs once per
    # member per period inside the compiled loop.
    n = x.size
    if n <= 4:
        t0 = t1 = t2 = t3 = 0.0
        for i in range(n):
            acc = u * Bd[i]
            for j in range(n):
                acc += Ad[i, j] * x[j]
            if i == 0:
                t0 = acc
            elif i == 1:
                t1 = acc
            elif i == 2:
                t2 = acc
            else:
                t3 = acc
        if n > 0:
            x[0] = t0
        if n > 1:
            x[1] = t1
        if n > 2:
            x[2] = t2
        if n > 3:
            x[3] = t3
        return
    tmp = np.empty(n)
    for i in range(n):
        acc = u * Bd[i]
        for j in range(n):
            acc += Ad[i, j] * x[j]
        tmp[i] = acc
    for i in range(n):
        x[i] = tmp[i]


@njit(cache=True, error_model="numpy")
def _robust(
    gains: FloatArray, d0: float, d1: float, d2: float, err: float, phi2: float, u: float,
    opt: FloatArray, umax: float, dt: float,
) -> None:  # fmt: skip
    ng = gains.size
    normalised, nu, leakage, dead_zone, freeze = opt[0], opt[1], opt[2], opt[3], opt[4]
    has_lower, has_upper = opt[5], opt[6]
    scale = 1.0 / (1.0 + nu * phi2) if normalised != 0.0 else 1.0
    active = True
    if dead_zone > 0.0 and abs(err) < dead_zone:
        active = False
    if freeze != 0.0 and abs(u) > umax:
        active = False
    for j in range(ng):
        old = gains[j]
        dj = d0 if j == 0 else (d1 if j == 1 else d2)
        g = old + (dj * scale if active else 0.0)
        if leakage > 0.0:
            g = g - leakage * dt * (old - opt[N_OPT_FIXED + 2 * ng + j])
        if has_lower != 0.0 and g < opt[N_OPT_FIXED + j]:
            g = opt[N_OPT_FIXED + j]
        if has_upper != 0.0 and g > opt[N_OPT_FIXED + ng + j]:
            g = opt[N_OPT_FIXED + ng + j]
        gains[j] = g


@njit(cache=True, error_model="numpy")
def _model_block(P: FloatArray, m0: int, nm: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(Ad, Bd, C)`` of the reference model stored in ``P`` from offset ``m0``."""
    Ad = P[m0 : m0 + nm * nm].reshape((nm, nm))
    Bd = P[m0 + nm * nm : m0 + nm * nm + nm]
    C = P[m0 + nm * nm + nm : m0 + nm * nm + 2 * nm]
    return Ad, Bd, C


@njit(cache=True, error_model="numpy")
def mit2023_unpack(
    P: FloatArray,
) -> tuple[float, float, float, float, float, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The 2023 law's parameters out of its row ``P`` (once per plant in long loops)."""
    nm = int(P[3])
    o0 = 6
    opt = P[o0 : o0 + N_OPT_FIXED + 3 * 2]
    Ad, Bd, C = _model_block(P, o0 + N_OPT_FIXED + 3 * 2, nm)
    return P[0], P[1], P[2], P[4], P[5], opt, Ad, Bd, C


@njit(cache=True, error_model="numpy")
def mit2023_core(
    dt: float, tf: float, umax: float, rate_k: float, rate_lam: float, opt: FloatArray,
    Ad: FloatArray, Bd: FloatArray, C: FloatArray, S: FloatArray, r: float, y: float,
) -> float:  # fmt: skip
    """One sample of the 2023 law from unpacked parameters; ``S`` updated in place."""
    nm = C.size
    xm = S[6 : 6 + nm]
    theta_m = _filter_out(C, xm)
    err = y - theta_m
    e = r - y
    k, lam = S[0], S[1]
    u = pid_core(k, 0.0, k * lam, S[2:5], e, dt, tf, umax)
    reg = theta_m * err
    _robust(
        S[0:2], -rate_k * dt * reg, -rate_lam * dt * reg, 0.0, err, theta_m * theta_m, u,
        opt, umax, dt,
    )  # fmt: skip
    S[5] = theta_m
    _filter_advance(Ad, Bd, xm, r)
    return u


@njit(cache=True, error_model="numpy")
def _mit2023(P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    dt, tf, umax, rk, rl, opt, Ad, Bd, C = mit2023_unpack(P)
    return mit2023_core(dt, tf, umax, rk, rl, opt, Ad, Bd, C, S, r, y)


@njit(cache=True, error_model="numpy")
def _mit2019(P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    dt, tf, umax = P[0], P[1], P[2]
    nm = int(P[3])
    rates = P[4:7]
    o0 = 7
    opt = P[o0 : o0 + N_OPT_FIXED + 3 * 3]
    b = P[o0 + N_OPT_FIXED + 9]
    m0 = o0 + N_OPT_FIXED + 10
    Ad, Bd, C = _model_block(P, m0, nm)
    s0 = m0 + nm * nm + 2 * nm
    As = P[s0 : s0 + 16].reshape((4, 4))
    Bs = P[s0 + 16 : s0 + 20]
    xm = S[7 : 7 + nm]
    xs = S[7 + nm : 11 + nm]
    theta_m = _filter_out(C, xm)
    err = y - theta_m
    e = r - y
    u = pid_core(S[0], S[1], S[2], S[3:6], e, dt, tf, umax)
    p_kp = b * xs[1]  # dtheta/dKp = b s/Dm e   -> z'
    p_ki = b * xs[0]  # dtheta/dKi = b /Dm e    -> z
    p_kd = b * xs[2]  # dtheta/dKd = b s^2/Dm e -> z''
    phi2 = p_kp * p_kp + p_ki * p_ki + p_kd * p_kd
    _robust(
        S[0:3], -rates[0] * dt * err * p_kp, -rates[1] * dt * err * p_ki,
        -rates[2] * dt * err * p_kd, err, phi2, u, opt, umax, dt,
    )  # fmt: skip
    S[6] = theta_m
    _filter_advance(Ad, Bd, xm, r)
    _filter_advance(As, Bs, xs, e)
    return u


@njit(cache=True, error_model="numpy")
def controller_step(code: int, P: FloatArray, S: FloatArray, r: float, y: float) -> float:
    """One sample of controller ``code`` with parameters ``P``; state ``S`` updated in place."""
    if code == PID_CODE:
        return pid_core(P[0], P[1], P[2], S, r - y, P[3], P[4], P[5])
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
