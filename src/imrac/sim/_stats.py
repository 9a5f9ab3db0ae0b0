"""The sampled loop reduced to tracking statistics, for campaigns over many plants.

A campaign of 10,000 plants × 78 s at 1 kHz has 780 million plant-periods per controller:
recording every signal (:func:`imrac.sim.simulate_loop`) would need tens of gigabytes.  This
kernel runs the same loop — the same controller kernels, actuator and encoder functions as
:mod:`imrac.sim._compiled` — and keeps only what the robustness summary needs per plant: the
largest, mean absolute and RMS tracking error and whether the joint diverged.  Measurement noise
is drawn inside the kernel from the caller's ``numpy.random.Generator`` (numba runs it), so a
chunk's result depends only on its seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._numba import njit
from ..control._kernels import controller_step
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._leg import LegModel
from ..plants._leg_kernel import leg_rk4_one
from ._compiled import actuate, delayed, quantise
from ._sampled import DIVERGED_RAD, ZOHPlant

FloatArray = NDArray[np.float64]

__all__ = ["TrackingStats", "leg_tracking_stats", "tracking_stats"]


@njit(cache=True, error_model="numpy", inline="always")
def _track(
    th: float, r: float, me: float, sae: float, sse: float, limit: float
) -> tuple[bool, float, float, float]:
    """The running sums ``max |e|``, ``sum |e|``, ``sum e^2`` after one period at true angle
    ``th``; False (sums unchanged) once the joint has diverged.  Scalars only: an array
    argument would cost reference counting in the hot loop."""
    if not np.isfinite(th) or abs(th) > limit:
        return False, me, sae, sse
    e = r - th
    ae = abs(e)
    return True, max(me, ae), sae + ae, sse + e * e


@njit(cache=True, error_model="numpy", inline="always")
def _skip_noise(rng: np.random.Generator, noise_std: float, n: int) -> None:
    """Draw (and drop) the noise a diverged plant would have used: every plant consumes the
    same number of draws, so a plant's noise never depends on the plants before it."""
    if noise_std > 0.0:
        for _ in range(n):
            rng.normal(0.0, noise_std)


@njit(cache=True, error_model="numpy")
def _stats_loop(
    Ad: FloatArray, Bu: FloatArray, code: int, P: FloatArray, S: FloatArray,
    ref: FloatArray, noise_std: float, rng: np.random.Generator, v_max: float, pwm_full: float,
    q: float, delay: int, limit: float,
) -> tuple[FloatArray, NDArray[np.bool_]]:  # fmt: skip
    B = Ad.shape[0]
    K = ref.shape[0]
    st = np.zeros((B, 4))
    diverged = np.zeros(B, dtype=np.bool_)
    buf = np.zeros((max(delay, 1), 1))
    sat_v = 0.999 * v_max
    for b in range(B):
        buf[:] = 0.0
        Pb = P[b]  # one view per plant: a slice per period costs atomic reference counting
        Sb = S[b]
        a00, a01, a02 = Ad[b, 0, 0], Ad[b, 0, 1], Ad[b, 0, 2]
        a10, a11, a12 = Ad[b, 1, 0], Ad[b, 1, 1], Ad[b, 1, 2]
        a20, a21, a22 = Ad[b, 2, 0], Ad[b, 2, 1], Ad[b, 2, 2]
        b0, b1, b2 = Bu[b, 0], Bu[b, 1], Bu[b, 2]
        x0 = x1 = x2 = 0.0
        me = sae = sse = 0.0
        n_sat = 0.0
        for k in range(K):
            ok, me, sae, sse = _track(x0, ref[k], me, sae, sse, limit)
            if not ok:
                diverged[b] = True
                _skip_noise(rng, noise_std, K - k)
                break
            y = quantise(delayed(buf, 0, delay, x0), q)
            if noise_std > 0.0:
                y += rng.normal(0.0, noise_std)
            vv = actuate(controller_step(code, Pb, Sb, ref[k], y), v_max, pwm_full)
            if abs(vv) >= sat_v:
                n_sat += 1.0
            x0, x1, x2 = (
                a00 * x0 + a01 * x1 + a02 * x2 + b0 * vv,
                a10 * x0 + a11 * x1 + a12 * x2 + b1 * vv,
                a20 * x0 + a21 * x1 + a22 * x2 + b2 * vv,
            )
        st[b, 0], st[b, 1], st[b, 2], st[b, 3] = me, sae, sse, n_sat
    return st, diverged


@njit(cache=True, error_model="numpy")
def _leg_stats_loop(
    consts: FloatArray, steps: NDArray[np.int64], dt: float, codes: NDArray[np.int64],
    P0: FloatArray, S0: FloatArray, P1: FloatArray, S1: FloatArray, ref: FloatArray,
    noise_std: float, rng: np.random.Generator, v_max: float, pwm_full: float, q: float,
    delay: int, limit: float, tau: FloatArray,
) -> tuple[FloatArray, NDArray[np.bool_]]:  # fmt: skip
    # Legs b = 0..B-1, each its own constants consts[b] and RK4 sub-steps steps[b]; the hip
    # (joint 0) and knee (joint 1) controllers in P0/S0 and P1/S1; ref (K, 2).
    B = consts.shape[0]
    K = ref.shape[0]
    st = np.zeros((B, 2, 4))
    diverged = np.zeros(B, dtype=np.bool_)
    buf = np.zeros((max(delay, 1), 2))
    sat_v = 0.999 * v_max
    for b in range(B):
        buf[:] = 0.0
        c = consts[b]
        p0, s0, p1, s1 = P0[b], S0[b], P1[b], S1[b]
        h = dt / steps[b]
        x0 = x1 = x2 = x3 = x4 = x5 = 0.0
        m0 = a0 = e0 = m1 = a1 = e1 = 0.0
        n0 = n1 = 0.0
        for k in range(K):
            ok0, m0, a0, e0 = _track(x0, ref[k, 0], m0, a0, e0, limit)
            ok1, m1, a1, e1 = _track(x1, ref[k, 1], m1, a1, e1, limit)
            if not (ok0 and ok1):
                diverged[b] = True
                _skip_noise(rng, noise_std, 2 * (K - k))
                break
            y0 = quantise(delayed(buf, 0, delay, x0), q)
            if noise_std > 0.0:
                y0 += rng.normal(0.0, noise_std)
            y1 = quantise(delayed(buf, 1, delay, x1), q)
            if noise_std > 0.0:
                y1 += rng.normal(0.0, noise_std)
            v0 = actuate(controller_step(codes[0], p0, s0, ref[k, 0], y0), v_max, pwm_full)
            v1 = actuate(controller_step(codes[1], p1, s1, ref[k, 1], y1), v_max, pwm_full)
            if abs(v0) >= sat_v:
                n0 += 1.0
            if abs(v1) >= sat_v:
                n1 += 1.0
            x0, x1, x2, x3, x4, x5 = leg_rk4_one(
                x0, x1, x2, x3, x4, x5, v0, v1, tau[k, 0], tau[k, 1], c, 0, h, steps[b]
            )
        st[b, 0, 0], st[b, 0, 1], st[b, 0, 2], st[b, 0, 3] = m0, a0, e0, n0
        st[b, 1, 0], st[b, 1, 1], st[b, 1, 2], st[b, 1, 3] = m1, a1, e1, n1
    return st, diverged


class TrackingStats(dict[str, Any]):
    """``me``, ``ae``, ``rms`` (rad), ``saturated`` (share of periods with the voltage at the
    limit, counted until divergence) and ``diverged`` per plant (NaN statistics if diverged)."""


def tracking_stats(
    plants: ZOHPlant,
    controller: Any,
    reference_rad: FloatArray,
    *,
    actuator: ActuatorChain,
    sensor: SensorChain,
    rng: np.random.Generator,
    diverged_rad: float = DIVERGED_RAD,
) -> TrackingStats:
    """Track ``reference_rad`` with ``controller`` on every plant of a one-joint batch.

    Parameters
    ----------
    plants : ZOHPlant
        A batch of (perturbed) joint models, discretised at the control period.
    controller : controller with compiled kernels
        PID, PD or an MIT law (its gains shared by every plant: one design, many plants).
    reference_rad : ndarray (K,)
        Desired angle per period.
    actuator, sensor : ActuatorChain, SensorChain
    rng : numpy.random.Generator
        Seeds the measurement noise: plant ``b`` uses draws ``b K .. (b + 1) K - 1`` of its
        stream, whether or not earlier plants diverged.

    Returns
    -------
    TrackingStats
        Arrays of shape (N,).

    Examples
    --------
    >>> from imrac.control import PD
    >>> from imrac.plants import PRESETS
    >>> s = tracking_stats(ZOHPlant([PRESETS["amiri2023:hip"]] * 2, 1e-3), PD(1.0, 0.05),
    ...                    np.full(2000, 0.1), actuator=ActuatorChain(), sensor=SensorChain(),
    ...                    rng=np.random.default_rng(0))
    >>> s["rms"].shape, bool(s["diverged"].any())
    ((2,), False)
    """
    B = plants.size
    code, P, S = _kernel_rows(controller, B, "tracking_stats")
    ref = np.ascontiguousarray(np.asarray(reference_rad, dtype=float).reshape(-1))
    sums, div = _stats_loop(
        np.ascontiguousarray(plants.Ad), np.ascontiguousarray(plants.Bu),
        code, P, S, ref, float(sensor.noise_std_rad),
        rng, *_chain_args(actuator, sensor), float(diverged_rad),
    )  # fmt: skip
    return _finish(sums, div, ref.shape[0])


def _kernel_rows(controller: Any, n: int, who: str) -> tuple[int, FloatArray, FloatArray]:
    """The controller's kernel code, parameter rows and initial state rows for ``n`` plants."""
    if not (hasattr(controller, "kernel_specs") and hasattr(controller, "pack_state")):
        raise ValueError(f"{who} needs controllers with compiled kernels")
    code, P = controller.kernel_specs(n)
    S = controller.pack_state(controller.initial_state((n,)))
    return (int(code), np.ascontiguousarray(P, dtype=np.float64),
            np.ascontiguousarray(S, dtype=np.float64))  # fmt: skip


def _chain_args(actuator: ActuatorChain, sensor: SensorChain) -> tuple[float, float, float, int]:
    v_max = np.inf if actuator.v_max is None else float(actuator.v_max)
    pwm_full = 0.0 if actuator.pwm_bits is None else float((1 << actuator.pwm_bits) - 1)
    q = 0.0 if sensor.counts_per_rev is None else 2.0 * np.pi / sensor.counts_per_rev
    return v_max, pwm_full, q, int(sensor.delay_samples)


def _finish(sums: FloatArray, div: NDArray[np.bool_], K: int) -> TrackingStats:
    me, ae, rms = sums[..., 0].copy(), sums[..., 1] / K, np.sqrt(sums[..., 2] / K)
    for a in (me, ae, rms):
        a[div] = np.nan
    return TrackingStats(me=me, ae=ae, rms=rms, saturated=sums[..., 3] / K, diverged=div)


def leg_tracking_stats(
    legs: Sequence[LegModel],
    controllers: tuple[Any, Any],
    reference_rad: FloatArray,
    *,
    dt: float,
    actuator: ActuatorChain,
    sensor: SensorChain,
    rng: np.random.Generator,
    diverged_rad: float = DIVERGED_RAD,
    torque: FloatArray | None = None,
) -> dict[str, TrackingStats]:
    """Track a (hip, knee) reference on every leg of a list of nonlinear leg models.

    The counterpart of :func:`tracking_stats` for the coupled two-link leg
    (:class:`~imrac.plants.LegModel`, RK4 with each leg's default sub-steps for ``dt``): both
    joints move together, each leg from rest at zero angles, with the external (interaction)
    torque ``torque`` (K, 2) in N m on hip and knee, or none.

    Parameters
    ----------
    legs : sequence of LegModel
        One model per plant (e.g. perturbed physical parameters), none locked.
    controllers : (hip controller, knee controller)
        With compiled kernels; shared by every leg.
    reference_rad : ndarray (K, 2)
        Desired hip and knee angles per period.
    dt : float
        Control period, s.
    actuator, sensor : ActuatorChain, SensorChain
    rng : numpy.random.Generator
        Seeds the measurement noise: per leg, period, then joint; leg ``b`` uses draws
        ``2 b K .. 2 (b + 1) K - 1`` whether or not earlier legs diverged.

    Returns
    -------
    dict
        ``{"hip": TrackingStats, "knee": TrackingStats}``, arrays of shape (n_legs,); a leg
        counts as diverged on both joints when either leaves ``diverged_rad``.  Each also
        holds ``final_state``: the controller's kernel state rows (n_legs, n_state) at the
        end of the walk (an adaptive law's gains come first).

    Examples
    --------
    >>> from imrac.control import PD
    >>> from imrac.plants import virtual_leg
    >>> leg = LegModel(virtual_leg("amiri2023:hip", "amiri2023:knee"))
    >>> s = leg_tracking_stats([leg], (PD(1.0, 0.05), PD(0.2, 0.05)), np.full((500, 2), 0.05),
    ...                        dt=1e-3, actuator=ActuatorChain(), sensor=SensorChain(),
    ...                        rng=np.random.default_rng(0))
    >>> s["hip"]["rms"].shape, bool(s["knee"]["diverged"][0])
    ((1,), False)
    """
    n = len(legs)
    ref = np.ascontiguousarray(np.asarray(reference_rad, dtype=float))
    if ref.ndim != 2 or ref.shape[1] != 2:
        raise ValueError(f"reference_rad must have shape (K, 2), got {ref.shape}")
    if n == 0:
        raise ValueError("no leg given")
    for leg in legs:
        if not isinstance(leg, LegModel) or leg.locked != "none":
            raise ValueError("legs must be LegModel instances with no joint locked")
    rows = [_kernel_rows(ctrl, n, "leg_tracking_stats") for ctrl in controllers]
    tau = np.zeros((ref.shape[0], 2)) if torque is None else np.asarray(torque, dtype=float)
    if tau.shape != ref.shape or not np.all(np.isfinite(tau)):
        raise ValueError(f"torque must be finite with the reference's shape {ref.shape}")
    tau = np.ascontiguousarray(tau)
    consts = np.ascontiguousarray(np.stack([leg._consts for leg in legs]))
    steps = np.array([leg.default_substeps(dt) for leg in legs], dtype=np.int64)
    sums, div = _leg_stats_loop(
        consts, steps, float(dt), np.array([rows[0][0], rows[1][0]], dtype=np.int64),
        rows[0][1], rows[0][2], rows[1][1], rows[1][2], ref, float(sensor.noise_std_rad), rng,
        *_chain_args(actuator, sensor), float(diverged_rad), tau,
    )  # fmt: skip
    out = {j: _finish(sums[:, i], div, ref.shape[0]) for i, j in enumerate(("hip", "knee"))}
    for i, j in enumerate(("hip", "knee")):
        out[j]["final_state"] = rows[i][2]  # the kernel advanced the state rows in place
    return out
