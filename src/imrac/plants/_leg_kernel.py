"""Compiled (numba) right-hand side and RK4 stepper of the two-link leg with DC motors.

This is the only implementation of the leg dynamics: :class:`imrac.plants.LegModel` calls it
for ``rhs`` and its stepper for every control period.  The equations are derived in
``docs/derivations.md`` ("Joint models from physics"):

``M_q(q) q'' = tau_motor - V_q(q, q') - G_q(q) - damping + tau_ext`` and
``L di/dt = U - R i - Kb N q'`` per motor, in the joint coordinates ``q = [hip, knee]``.

Constants (``consts``, float64 array):
``[m11_const, mq22, m22, h, g1, g2, inv_L1, inv_L2, lin (4x4, row-major)]`` where ``lin`` maps
``[q1', q2', i1, i2]`` to ``[torque on q1, torque on q2, di1/dt - U1/L1, di2/dt - U2/L2]``.
``locked``: 0 none, 1 hip held, 2 knee held.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .._numba import njit

FloatArray = NDArray[np.float64]

__all__ = ["leg_rhs", "leg_rk4", "leg_rk4_one"]


@njit(cache=True, fastmath=False)
def _rhs_one(
    x0: float, x1: float, x2: float, x3: float, x4: float, x5: float,
    u0: float, u1: float, t0: float, t1: float, c: FloatArray, locked: int,
) -> tuple[float, float, float, float, float, float]:  # fmt: skip
    q1, q2, w1, w2 = x0, x1, x2, x3
    if locked == 1:
        w1 = 0.0
    elif locked == 2:
        w2 = 0.0
    # lin @ [w1, w2, i1, i2] with the state's own velocities (x2, x3), as in x[:, 2:] @ lin.
    lin0 = x2 * c[8] + x3 * c[12] + x4 * c[16] + x5 * c[20]
    lin1 = x2 * c[9] + x3 * c[13] + x4 * c[17] + x5 * c[21]
    lin2 = x2 * c[10] + x3 * c[14] + x4 * c[18] + x5 * c[22]
    lin3 = x2 * c[11] + x3 * c[15] + x4 * c[19] + x5 * c[23]
    h = c[3]
    hs = h * math.sin(q2)
    hc = h * math.cos(q2)
    dphi2 = w1 - w2
    w1sq = w1 * w1
    gs2 = c[5] * math.sin(q1 - q2)
    r1 = lin0 - hs * (dphi2 * dphi2 - w1sq) - c[4] * math.sin(q1) - gs2 + t0
    r2 = lin1 - hs * w1sq + gs2 + t1
    if locked == 0:
        mq11 = c[0] + 2.0 * hc
        mq12 = -(hc + c[2])
        inv_det = 1.0 / (mq11 * c[1] - mq12 * mq12)
        a1 = (c[1] * r1 - mq12 * r2) * inv_det
        a2 = (mq11 * r2 - mq12 * r1) * inv_det
        d0, d1 = w1, w2
    elif locked == 1:
        # The constraint torque only enters the locked row; the free row keeps M22.
        d0, d1, a1, a2 = 0.0, w2, 0.0, r2 / c[1]
    else:
        d0, d1, a1, a2 = w1, 0.0, r1 / (c[0] + 2.0 * hc), 0.0
    return d0, d1, a1, a2, lin2 + u0 * c[6], lin3 + u1 * c[7]


@njit(cache=True)
def leg_rhs(
    x: FloatArray, u: FloatArray, tau: FloatArray, c: FloatArray, locked: int
) -> FloatArray:
    """``dx/dt`` for a batch: ``x`` (n, 6), ``u`` (n, 2), ``tau`` (n, 2)."""
    n = x.shape[0]
    out = np.empty((n, 6))
    for b in range(n):
        d = _rhs_one(
            x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], x[b, 5],
            u[b, 0], u[b, 1], tau[b, 0], tau[b, 1], c, locked,
        )  # fmt: skip
        for k in range(6):
            out[b, k] = d[k]
    return out


@njit(cache=True, inline="always")
def leg_rk4_one(
    s0: float, s1: float, s2: float, s3: float, s4: float, s5: float,
    u0: float, u1: float, t0: float, t1: float, c: FloatArray, locked: int, h: float, steps: int,
) -> tuple[float, float, float, float, float, float]:  # fmt: skip
    """Classical RK4 of one leg's state, ``steps`` steps of ``h`` with ``u``, ``tau`` held."""
    half = 0.5 * h
    for _ in range(steps):
        k1 = _rhs_one(s0, s1, s2, s3, s4, s5, u0, u1, t0, t1, c, locked)
        k2 = _rhs_one(
            s0 + half * k1[0], s1 + half * k1[1], s2 + half * k1[2],
            s3 + half * k1[3], s4 + half * k1[4], s5 + half * k1[5],
            u0, u1, t0, t1, c, locked,
        )  # fmt: skip
        k3 = _rhs_one(
            s0 + half * k2[0], s1 + half * k2[1], s2 + half * k2[2],
            s3 + half * k2[3], s4 + half * k2[4], s5 + half * k2[5],
            u0, u1, t0, t1, c, locked,
        )  # fmt: skip
        k4 = _rhs_one(
            s0 + h * k3[0], s1 + h * k3[1], s2 + h * k3[2],
            s3 + h * k3[3], s4 + h * k3[4], s5 + h * k3[5],
            u0, u1, t0, t1, c, locked,
        )  # fmt: skip
        w = h / 6.0
        s0 += w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
        s1 += w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
        s2 += w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
        s3 += w * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
        s4 += w * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
        s5 += w * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
    return s0, s1, s2, s3, s4, s5


@njit(cache=True)
def leg_rk4(
    x: FloatArray, u: FloatArray, tau: FloatArray, c: FloatArray, locked: int, h: float, steps: int
) -> FloatArray:
    """:func:`leg_rk4_one` for a batch: ``x`` (n, 6), ``u`` (n, 2), ``tau`` (n, 2)."""
    n = x.shape[0]
    out = np.empty((n, 6))
    for b in range(n):
        r = leg_rk4_one(
            x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], x[b, 5],
            u[b, 0], u[b, 1], tau[b, 0], tau[b, 1], c, locked, h, steps,
        )  # fmt: skip
        for k in range(6):
            out[b, k] = r[k]
    return out
