"""Compiled sampled loop for the standard components (any batch, several joints).

The per-period Python overhead of :func:`imrac.sim.simulate_loop` (tens of µs) dominates long
walks.  For the standard pieces — exact ZOH joints (:class:`ZOHPlant` / :class:`LinearJoints`)
or the nonlinear leg, controllers with compiled kernels (PID, PD, both MIT laws, per joint),
the actuator chain (saturation, PWM) and the sensor chain (delay, encoder, noise) — the same
loop runs inside numba.  It calls the very kernels the controllers' ``step`` and the leg's
stepper call (:mod:`imrac.control._kernels`, :mod:`imrac.plants._leg_kernel`), so nothing is
implemented twice; the tests check that both paths give the same record.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._numba import njit
from ..control._kernels import MIT2019_CODE, MIT2023_CODE, controller_step
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._leg_kernel import leg_rk4

FloatArray = NDArray[np.float64]

__all__ = ["compiled_loop"]


@njit(cache=True)
def actuate(u: float, v_max: float, pwm_full: float) -> float:
    """Voltage the driver applies for command ``u``: saturation, then PWM quantisation."""
    if v_max < np.inf:
        vv = min(max(u, -v_max), v_max)
        if pwm_full > 0.0:
            duty = np.rint(abs(vv) / v_max * pwm_full)
            return float(-(duty / pwm_full * v_max) if vv < 0.0 else duty / pwm_full * v_max)
        return float(vv)
    return float(u)


@njit(cache=True)
def quantise(angle: float, q: float) -> float:
    """Encoder reading of ``angle`` with resolution ``q`` rad (0: none)."""
    return float(np.floor(angle / q) * q) if q > 0.0 else angle


@njit(cache=True, error_model="numpy", inline="always")
def delayed(buf: FloatArray, j: int, delay: int, th: float) -> float:
    """Push ``th`` into delay line ``j`` (``buf[:, j]``); the angle ``delay`` periods old."""
    if delay == 0:
        return th
    seen = float(buf[0, j])
    for d in range(delay - 1):
        buf[d, j] = buf[d + 1, j]
    buf[delay - 1, j] = th
    return seen


@njit(cache=True)
def _loop(
    kind: int, Ad: FloatArray, Bu: FloatArray, Bt: FloatArray, has_bt: bool,
    leg_c: FloatArray, leg_lock: int, leg_h: float, leg_steps: int, x0: FloatArray,
    codes: NDArray[np.int64], P: FloatArray, S: FloatArray,
    ref: FloatArray, tau: FloatArray, has_tau: bool, noise: FloatArray, has_noise: bool,
    v_max: float, pwm_full: float, q: float, delay: int,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:  # fmt: skip
    # Shapes: ref/tau/noise (K, B, J); Ad (B, J, 3, 3), Bu/Bt (B, J, 3); codes (B, J);
    # P (B, J, nP); S (B, J, nS); x0 (B, nx).
    K, B, J = ref.shape
    angle = np.empty((K, B, J))
    meas = np.empty((K, B, J))
    cmd = np.empty((K, B, J))
    volt = np.empty((K, B, J))
    gains = np.full((K, B, J, 3), np.nan)
    theta_m = np.full((K, B, J), np.nan)
    x = x0.copy()
    th = np.empty((B, J))
    buf = np.empty((max(delay, 1), B * J))  # delay line of member b, joint j: column b J + j
    # Delay line filled with the initial angles (the joint was at rest before t = 0).
    for b in range(B):
        for j in range(J):
            th[b, j] = x[b, 3 * j] if kind == 0 else x[b, j]
            for d in range(delay):
                buf[d, b * J + j] = th[b, j]
    v = np.empty((B, J))
    ul = np.empty((B, 2))
    tl = np.zeros((B, 2))
    new = np.empty(3)
    for k in range(K):
        for b in range(B):
            for j in range(J):
                th[b, j] = x[b, 3 * j] if kind == 0 else x[b, j]
            for j in range(J):
                y = quantise(delayed(buf, b * J + j, delay, th[b, j]), q)
                if has_noise:
                    y = y + noise[k, b, j]
                u = controller_step(codes[b, j], P[b, j], S[b, j], ref[k, b, j], y)
                vv = actuate(u, v_max, pwm_full)
                v[b, j] = vv
                angle[k, b, j] = th[b, j]
                meas[k, b, j] = y
                cmd[k, b, j] = u
                volt[k, b, j] = vv
                if codes[b, j] == MIT2023_CODE:
                    gains[k, b, j, 0] = S[b, j, 0]
                    gains[k, b, j, 1] = S[b, j, 1]
                    theta_m[k, b, j] = S[b, j, 5]
                elif codes[b, j] == MIT2019_CODE:
                    gains[k, b, j, 0] = S[b, j, 0]
                    gains[k, b, j, 1] = S[b, j, 1]
                    gains[k, b, j, 2] = S[b, j, 2]
                    theta_m[k, b, j] = S[b, j, 6]
            if kind == 0:
                for j in range(J):
                    tj = tau[k, b, j] if has_tau else 0.0
                    for a in range(3):
                        acc = 0.0
                        for c in range(3):
                            acc += Ad[b, j, a, c] * x[b, 3 * j + c]
                        acc += Bu[b, j, a] * v[b, j]
                        if has_bt and has_tau:
                            acc += Bt[b, j, a] * tj
                        new[a] = acc
                    for a in range(3):
                        x[b, 3 * j + a] = new[a]
            else:
                ul[b, 0] = v[b, 0]
                ul[b, 1] = v[b, 1]
                if has_tau:
                    tl[b, 0] = tau[k, b, 0]
                    tl[b, 1] = tau[k, b, 1]
        if kind == 1:
            xn = leg_rk4(x, ul, tl, leg_c, leg_lock, leg_h, leg_steps)
            for b in range(B):
                for a in range(6):
                    x[b, a] = xn[b, a]
    return angle, meas, cmd, volt, gains, theta_m


def _controllers(controller: Any, n_joints: int) -> list[Any] | None:
    parts = list(getattr(controller, "controllers", [controller]))
    if len(parts) != n_joints:
        return None
    for c in parts:
        if not (hasattr(c, "kernel_specs") and hasattr(c, "pack_state")):
            return None
    return parts


def compiled_loop(
    plant: Any,
    controller: Any,
    ref: FloatArray,
    *,
    actuator: ActuatorChain,
    sensor: SensorChain,
    torque: FloatArray | None,
    rng: np.random.Generator | None,
    initial_angles: FloatArray | None,
) -> dict[str, Any] | None:
    """Run the loop compiled when every component is supported; None otherwise.

    ``ref`` and ``torque`` are (K, batch, n_joints).  Returns the arrays of a
    :class:`~imrac.sim.LoopRecord` (without ``time`` and ``reference``).
    """
    from ..plants._leg import LegStepper
    from ._sampled import LinearJoints, ZOHPlant

    K, B, J = ref.shape
    if isinstance(plant, LinearJoints):
        z = plant._zoh  # joints = the plants of the inner ZOH batch, shared by every member
        Ad = np.broadcast_to(z.Ad[None], (B, *z.Ad.shape))
        Bu = np.broadcast_to(z.Bu[None], (B, *z.Bu.shape))
        Bt_src = z.Bt
        Bt = np.zeros_like(Bu) if Bt_src is None else np.broadcast_to(Bt_src[None], Bu.shape)
    elif isinstance(plant, ZOHPlant) and J == 1 and plant.size in (1, B):
        z = plant  # one joint; members are the plants of the batch
        Ad = np.broadcast_to(z.Ad, (B, 3, 3))[:, None]
        Bu = np.broadcast_to(z.Bu, (B, 3))[:, None]
        Bt_src = z.Bt
        Bt = np.zeros_like(Bu) if Bt_src is None else np.broadcast_to(Bt_src, (B, 3))[:, None]
    else:
        z = None
    if z is not None:
        kind = 0
        if torque is not None and z.Bt is None:
            return None
        leg_c, leg_lock, leg_h, leg_steps = np.zeros(1), 0, 0.0, 0
    elif isinstance(plant, LegStepper):
        kind = 1
        Ad = np.zeros((B, J, 3, 3))
        Bu = Bt = np.zeros((B, J, 3))
        m = plant.model
        leg_c, leg_lock = m._consts, m._lock_code
        leg_h, leg_steps = plant.dt / plant.substeps, plant.substeps
    else:
        return None
    parts = _controllers(controller, J)
    if parts is None:
        return None
    specs = []
    for c in parts:
        try:
            specs.append(c.kernel_specs(B))
        except ValueError:
            return None
    states = [c.pack_state(c.initial_state((B,))) for c in parts]  # (B, nS_j)
    P = np.zeros((B, J, max(p.shape[1] for _, p in specs)))
    S = np.zeros((B, J, max(st.shape[1] for st in states)))
    codes = np.zeros((B, J), dtype=np.int64)
    for j, ((code, p), st) in enumerate(zip(specs, states, strict=True)):
        P[:, j, : p.shape[1]] = p
        S[:, j, : st.shape[1]] = st
        codes[:, j] = code
    x0 = np.ascontiguousarray(plant.initial_state(B, initial_angles), dtype=np.float64)
    noise = np.zeros((K, B, J))
    if sensor.noise_std_rad > 0.0:
        if rng is None:
            return None
        # The same stream, in the same order, as one draw of shape (B, J) per period.
        noise = rng.normal(0.0, sensor.noise_std_rad, size=(K, B, J))
    v_max = np.inf if actuator.v_max is None else float(actuator.v_max)
    pwm_full = 0.0 if actuator.pwm_bits is None else float((1 << actuator.pwm_bits) - 1)
    q = 0.0 if sensor.counts_per_rev is None else 2.0 * np.pi / sensor.counts_per_rev
    tau = np.zeros((K, B, J)) if torque is None else np.ascontiguousarray(torque)
    angle, meas, cmd, volt, gains, theta_m = _loop(
        kind, np.ascontiguousarray(Ad), np.ascontiguousarray(Bu), np.ascontiguousarray(Bt),
        z is not None and z.Bt is not None, leg_c, leg_lock, leg_h, leg_steps, x0,
        codes, P, S, np.ascontiguousarray(ref), tau, torque is not None,
        noise, sensor.noise_std_rad > 0.0, v_max, pwm_full, q, sensor.delay_samples,
    )  # fmt: skip
    signals: dict[str, FloatArray] = {}
    for j, c in enumerate(parts):
        names = getattr(c, "gain_names", ())
        for g, name in enumerate(names):
            if name not in signals:
                signals[name] = np.full((K, B, J), np.nan)
            signals[name][:, :, j] = gains[:, :, j, g]
        if names:
            if "theta_m" not in signals:
                signals["theta_m"] = np.full((K, B, J), np.nan)
            signals["theta_m"][:, :, j] = theta_m[:, :, j]
    return {
        "angle": angle,
        "measured": meas,
        "command": cmd,
        "voltage": volt,
        "signals": signals,
    }
