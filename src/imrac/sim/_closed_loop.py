"""View (a): the continuous closed loop ``C G / (1 + C G)`` evaluated exactly at sample times.

This is the loop of the papers' equations (2019 eq 29, 2023 eq 7): ideal controller, no
actuator limits.  The closed loop is realised in state space and discretised exactly with
a zero-order hold; for a step input the hold is exact, so the samples equal the continuous
step response (up to round-off), not an approximation of it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._checks import check_period
from .._choices import CRITERIA as CRITERIA
from .._choices import Criterion as Criterion
from ..control._pid import LinearController
from ..errors import InputError
from ..metrics._step import trapezoid_weights
from ..plants._batch import PlantBatch, as_plant_batch
from ..stability._poles import poles as poly_roots
from ._lti import lifted_step_outputs, poly_add, poly_mul, tf_realisation, zoh

FloatArray = NDArray[np.float64]

__all__ = [
    "CRITERIA", "MAX_SAMPLES", "ClosedLoop", "SimulationError", "closed_loop", "sample_times",
    "step_costs",
]  # fmt: skip


class SimulationError(InputError):
    """Simulation settings that cannot be used (bad horizon or period, size mismatch)."""


MAX_SAMPLES = 10_000_000
"""Samples per response at most: 80 MB per plant and signal, far beyond any joint step
(10 s at 1 ms is 10,001); a horizon or step past it is a typing error, not a simulation."""


def sample_times(t_end: float, dt: float) -> FloatArray:
    """Sample grid ``0, dt, 2 dt, ...`` up to and including ``t_end`` (within dt/1e6)."""
    dt = check_period(dt, SimulationError, "time step dt")
    if not (np.isfinite(t_end) and t_end > 0):
        raise SimulationError(f"horizon t_end must be positive, got {t_end!r}")
    if dt > t_end:
        raise SimulationError(f"time step dt = {dt:g} s is longer than the horizon {t_end:g} s")
    ratio = t_end / dt
    if not (np.isfinite(ratio) and ratio <= MAX_SAMPLES):
        raise SimulationError(f"horizon t_end / time step dt gives {ratio:.3g} samples; at most "
                              f"{MAX_SAMPLES:,} per response")  # fmt: skip
    n = int(np.floor(ratio + 1e-6)) + 1
    return np.arange(n, dtype=np.float64) * dt


class ClosedLoop:
    """Batched unity-feedback loop of plants and ideal linear controllers.

    Attributes
    ----------
    num, den : ndarray (N, .)
        Closed-loop transfer function coefficients, highest power first.
    loop_num, loop_den : ndarray (N, .)
        Open-loop ``L = C G``.
    poles : ndarray (N, n) complex
    stable : ndarray (N,) bool
    dc_gain : ndarray (N,) (NaN where unstable)
    static_gain : ndarray (N,)
        ``T(0)`` whether or not the loop is stable (the equilibrium it would settle to).
    cancelled : ndarray (N,) bool
        Loops where s = 0 cancels between numerator and denominator (PID with Ki = 0 in a
        PID batch); that root is NaN in ``poles``.
    """

    def __init__(self, plants: PlantBatch, controller: LinearController) -> None:
        cn, cd = controller.transfer_function()
        try:
            n = np.broadcast_shapes((plants.size,), (cn.shape[0],))[0]
        except ValueError:
            raise SimulationError(
                f"cannot broadcast {plants.size} plants against {cn.shape[0]} gain sets"
            ) from None
        self.size = n
        self.plants = plants.broadcast_to(n)
        if cn.shape[0] != n:
            cn = np.repeat(cn, n, axis=0)
            cd = np.repeat(cd, n, axis=0)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is refused below
            self.loop_num = poly_mul(cn, self.plants.num)
            self.loop_den = poly_mul(cd, self.plants.den)
            self.num = self.loop_num
            self.den = poly_add(self.loop_den, self.loop_num)
        if not (np.all(np.isfinite(self.num)) and np.all(np.isfinite(self.den))):
            # Gain x coefficient products beyond the float range (each factor finite).
            raise SimulationError(
                "the closed loop is out of numerical range: gains x plant coefficients overflow"
            )
        # A PID with Ki = 0 inside a PID batch keeps the controller's 1/s: then s divides both
        # the closed-loop numerator and denominator, and the root at s = 0 is a cancelled,
        # unobservable mode, not a pole of T(s).  It is reported as NaN and ignored.
        self.cancelled = (self.num[:, -1] == 0.0) & (self.den[:, -1] == 0.0)
        p = poly_roots(self.den)
        if np.any(self.cancelled):
            rows = np.flatnonzero(self.cancelled)
            at_zero = np.argmin(np.abs(p[rows]), axis=-1)
            p[rows, at_zero] = np.nan
        self.poles = p
        self.stable = np.all(np.isnan(p.real) | (p.real < 0.0), axis=-1)
        # DC gain of T: ratio of the lowest-order coefficients that are not both cancelled.
        lo = np.where(self.cancelled, -2, -1)
        num_lo = np.take_along_axis(self.num, (self.num.shape[1] + lo)[:, None], axis=1)[:, 0]
        den_lo = np.take_along_axis(self.den, (self.den.shape[1] + lo)[:, None], axis=1)[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            self.static_gain = num_lo / den_lo
        self.dc_gain = np.where(self.stable, self.static_gain, np.nan)

    def discretised(self, dt: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact ZOH discretisation ``(Ad, Bd, C)`` of every closed loop at period ``dt``."""
        A, B, C = tf_realisation(self.num, self.den)
        Ad, Bd = zoh(A, B, dt)
        if not (np.all(np.isfinite(Ad)) and np.all(np.isfinite(Bd))):
            raise SimulationError(
                "the closed loop cannot be discretised: coefficients out of numerical range"
            )
        return Ad, Bd, C

    def step_outputs(self, times: FloatArray, *, block: int = 128) -> FloatArray:
        """Closed-loop unit-step response sampled at ``times`` (uniform grid from 0)."""
        dt = float(times[1] - times[0]) if times.size > 1 else 1.0
        Ad, Bd, C = self.discretised(dt)
        # Unstable members are simulated too (a plot of a diverging loop is useful), but
        # their growth may overflow; that is expected, and their metrics are masked.
        with np.errstate(over="ignore", invalid="ignore"):
            return lifted_step_outputs(Ad, Bd, C, times.size, block=block)


def closed_loop(plant: object, controller: LinearController) -> ClosedLoop:
    """Closed loop of ``plant`` (anything :func:`as_plant_batch` takes) and ``controller``."""
    return ClosedLoop(as_plant_batch(plant), controller)


def _criterion_parts(criterion: Criterion) -> tuple[np.ufunc, bool]:
    """(pointwise function of the error, whether the integrand is weighted by t)."""
    if criterion in ("itae", "iae"):
        return np.abs, criterion == "itae"
    if criterion in ("ise", "itse"):
        return np.square, criterion == "itse"
    raise SimulationError(f"unknown criterion {criterion!r}; known: {', '.join(CRITERIA)}")


def criterion_cost(times: FloatArray, error: FloatArray, criterion: Criterion) -> FloatArray:
    """Integral criterion of ``error`` (..., T) on the sample grid ``times`` (trapezoid rule).

    The one definition of IAE/ISE/ITAE/ITSE as objectives, shared by :func:`step_costs` and
    the actuator-aware tuning objective.  ``error`` may be overwritten.
    """
    fn, time_weighted = _criterion_parts(criterion)
    w = trapezoid_weights(times)
    if time_weighted:
        w = w * times
    return np.asarray(fn(error, out=error) @ w)


def step_costs(
    plant: object,
    controller: LinearController,
    *,
    criterion: Criterion = "itae",
    t_end: float = 10.0,
    dt: float = 1e-3,
    chunk: int = 500,
    unstable_cost: float = np.inf,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Integral criterion of the unit-step error ``e = 1 - y`` for a batch of closed loops.

    The tuning objective of the 2023 paper (eqs 7-8) when ``criterion="itae"``: the
    closed loop is view (a), integrated with the trapezoid rule on the sample grid
    (:func:`imrac.metrics.trapezoid_weights`, the same rule as :func:`imrac.metrics.step_info`).

    Parameters
    ----------
    plant : plant or batch
    controller : PD or PID (batched gains)
    criterion : {"itae", "iae", "ise", "itse"}
    t_end, dt : float
        Horizon and sample period in s.
    chunk : int
        Loops simulated together (memory ~ chunk * samples doubles).
    unstable_cost : float
        Value reported for unstable loops (their integral is unbounded).

    Returns
    -------
    cost : ndarray (N,)
    stable : ndarray (N,) bool
    """
    _criterion_parts(criterion)  # validates the name before any work
    times = sample_times(t_end, dt)
    if chunk < 1:
        raise SimulationError(f"chunk must be >= 1, got {chunk}")
    loop = closed_loop(plant, controller)
    cost = np.full(loop.size, float(unstable_cost))
    idx = np.flatnonzero(loop.stable)
    if idx.size:
        Ad, Bd, C = loop.discretised(dt)
        Ad, Bd, C = Ad[idx], Bd[idx], C[idx]
        for s in range(0, idx.size, chunk):
            sl = slice(s, s + chunk)
            y = lifted_step_outputs(Ad[sl], Bd[sl], C[sl], times.size)
            np.subtract(1.0, y, out=y)  # y becomes the error e = 1 - y in place
            cost[idx[sl]] = criterion_cost(times, y, criterion)
    return cost, loop.stable
