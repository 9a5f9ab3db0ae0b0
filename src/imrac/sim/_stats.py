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

from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..control._kernels import controller_step
from ..plants._chain import ActuatorChain, SensorChain
from ._compiled import actuate, quantise
from ._sampled import DIVERGED_RAD, ZOHPlant

FloatArray = NDArray[np.float64]

__all__ = ["TrackingStats", "tracking_stats"]


@njit(cache=True, error_model="numpy")
def _stats_loop(
    Ad: FloatArray, Bu: FloatArray, codes: NDArray[np.int64], P: FloatArray, S: FloatArray,
    ref: FloatArray, noise_std: float, rng: np.random.Generator, v_max: float, pwm_full: float,
    q: float,
    delay: int, limit: float,
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:  # fmt: skip
    B = Ad.shape[0]
    K = ref.shape[0]
    me = np.zeros(B)
    sae = np.zeros(B)
    sse = np.zeros(B)
    diverged = np.zeros(B, dtype=np.bool_)
    x = np.zeros(3)
    new = np.zeros(3)
    buf = np.zeros(max(delay, 1))
    for b in range(B):
        x[:] = 0.0
        buf[:] = 0.0
        Pb = P[b]
        Sb = S[b]
        code = codes[b]
        for k in range(K):
            th = x[0]
            e = ref[k] - th
            if not np.isfinite(th) or abs(th) > limit:
                diverged[b] = True
                break
            ae = abs(e)
            if ae > me[b]:
                me[b] = ae
            sae[b] += ae
            sse[b] += e * e
            seen = th
            if delay > 0:
                seen = buf[0]
                for d in range(delay - 1):
                    buf[d] = buf[d + 1]
                buf[delay - 1] = th
            y = quantise(seen, q)
            if noise_std > 0.0:
                y += rng.normal(0.0, noise_std)
            u = controller_step(code, Pb, Sb, ref[k], y)
            vv = actuate(u, v_max, pwm_full)
            for a in range(3):
                acc = Bu[b, a] * vv
                for c in range(3):
                    acc += Ad[b, a, c] * x[c]
                new[a] = acc
            for a in range(3):
                x[a] = new[a]
    return me, sae / K, np.sqrt(sse / K), diverged


class TrackingStats(dict[str, Any]):
    """``me``, ``ae``, ``rms`` (rad) and ``diverged`` per plant (NaN statistics if diverged)."""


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
        Seeds the measurement noise.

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
    if not (hasattr(controller, "kernel_specs") and hasattr(controller, "pack_state")):
        raise ValueError("tracking_stats needs a controller with compiled kernels")
    code, P = controller.kernel_specs(B)
    S = controller.pack_state(controller.initial_state((B,)))
    ref = np.ascontiguousarray(np.asarray(reference_rad, dtype=float).reshape(-1))
    v_max = np.inf if actuator.v_max is None else float(actuator.v_max)
    pwm_full = 0.0 if actuator.pwm_bits is None else float((1 << actuator.pwm_bits) - 1)
    q = 0.0 if sensor.counts_per_rev is None else 2.0 * np.pi / sensor.counts_per_rev
    me, ae, rms, div = _stats_loop(
        np.ascontiguousarray(plants.Ad), np.ascontiguousarray(plants.Bu),
        np.full(B, code, dtype=np.int64), np.ascontiguousarray(P, dtype=np.float64),
        np.ascontiguousarray(S, dtype=np.float64), ref, float(sensor.noise_std_rad),
        rng, v_max, pwm_full, q, int(sensor.delay_samples),
        float(diverged_rad),
    )  # fmt: skip
    for a in (me, ae, rms):
        a[div] = np.nan
    return TrackingStats(me=me, ae=ae, rms=rms, diverged=div)
