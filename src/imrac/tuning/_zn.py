"""Ziegler-Nichols tuning (2019 Algorithm 1, eqs 30-32) and its relay-feedback variant.

Two ways to the ultimate gain ``Kcr`` and period ``Tu``:

* :func:`ultimate_gain_search` — Algorithm 1 as printed: a P-only loop whose gain is raised
  from zero by a step ``Ks`` until the simulated step response oscillates without growing or
  decaying; ``Tu`` is measured on that response.  Cross-checked against the analytic
  Routh-Hurwitz value (:func:`imrac.stability.ultimate_gain`).
* :func:`relay_autotune` — Åström-Hägglund relay feedback: a relay of amplitude ``d`` drives
  the joint into a small limit cycle of amplitude ``a``; ``Ku ~ 4 d / (pi a)`` (describing
  function) and ``Tu`` is the cycle's period.  The loop never approaches instability and the
  motion stays at a chosen, small amplitude: the variant that is safe on a person.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._checks import check_period
from ..control._pid import PD
from ..defaults import SUPPLY_V
from ..plants._batch import as_plant_batch
from ..plants._chain import ActuatorChain, SensorChain
from ..sim._closed_loop import ClosedLoop, sample_times
from ..sim._sampled import PlantStepper, ZOHPlant, simulate_loop
from ..stability._margins import ultimate_gain
from ._objective import TuningError

FloatArray = NDArray[np.float64]

__all__ = [
    "Oscillation",
    "RelayController",
    "RelayResult",
    "UltimateSearchResult",
    "measure_oscillation",
    "relay_autotune",
    "ultimate_gain_search",
    "zn_pd_gains",
    "zn_pid_gains",
]


def zn_pid_gains(kcr: float, tu_s: float) -> dict[str, float]:
    """Classic Ziegler-Nichols PID gains (2019 eqs 30-32).

    ``Kp = 0.6 Kcr``, ``Ki = 1.2 Kcr / Tu``, ``Kd = 3 Kcr Tu / 40``.

    Examples
    --------
    >>> g = zn_pid_gains(10.0, 0.5)
    >>> [round(v, 10) for v in g.values()]
    [6.0, 24.0, 0.375]
    """
    if not (np.isfinite(kcr) and kcr > 0 and np.isfinite(tu_s) and tu_s > 0):
        raise TuningError(f"Z-N needs a positive finite Kcr and Tu, got {kcr!r}, {tu_s!r}")
    return {"Kp": 0.6 * kcr, "Ki": 1.2 * kcr / tu_s, "Kd": 3.0 * kcr * tu_s / 40.0}


def zn_pd_gains(kcr: float, tu_s: float) -> dict[str, float]:
    """Z-N gains for the 2023 PD-type law ``u = K (e + Lambda de/dt)`` (IMRAC-ZN).

    The 2023 paper initialises IMRAC-ZN "by Z-N" without a rule for its PD structure.  We keep
    the Z-N PID's proportional gain and derivative time and drop the integral:
    ``K = Kp = 0.6 Kcr`` and ``Lambda = Td = Kd / Kp = Tu / 8``.  (The law has no integrator,
    so the Z-N integral time has nowhere to go; the steady-state error of the type-0 joint is
    then ``a4 / (a4 + K b)``.)

    Examples
    --------
    >>> {k: round(v, 12) for k, v in zn_pd_gains(10.0, 0.8).items()}
    {'K': 6.0, 'Lambda': 0.1}
    """
    pid = zn_pid_gains(kcr, tu_s)
    return {"K": pid["Kp"], "Lambda": pid["Kd"] / pid["Kp"]}


class Oscillation(NamedTuple):
    """Peaks of an oscillating response (arrays (N,) for a batch)."""

    growth: FloatArray
    """Amplitude ratio per period over the analysed window (1 = sustained)."""
    period_s: FloatArray
    """Mean peak-to-peak spacing in s (NaN if fewer than three peaks)."""
    amplitude: FloatArray
    """Mean peak amplitude about the centre line (half the peak-to-peak swing)."""
    n_peaks: NDArray[np.int64]
    """Peaks found in the window."""


def measure_oscillation(time: FloatArray, y: FloatArray, *, skip_s: float = 0.0) -> Oscillation:
    """Growth per period, period and amplitude of the oscillation in ``y`` (N, T).

    The centre line is the mean over the window; maxima of the deviation are located with
    three-point parabolic interpolation, so period and amplitude are resolved far below one
    sample.  Growth is ``(A_last / A_first) ** (1 / (n - 1))`` over the ``n`` maxima: a
    geometric mean per period, insensitive to where the window cuts the cycle.

    Parameters
    ----------
    time : ndarray (T,)
    y : ndarray (T,) or (N, T)
    skip_s : float
        Initial transient to ignore.
    """
    yy = np.atleast_2d(np.asarray(y, dtype=float))
    keep = time >= skip_s
    t, yy = time[keep], yy[:, keep]
    n = yy.shape[0]
    growth = np.full(n, np.nan)
    period = np.full(n, np.nan)
    amp = np.full(n, np.nan)
    count = np.zeros(n, dtype=np.int64)
    if t.size < 5:
        return Oscillation(growth, period, amp, count)
    h = float(t[1] - t[0])
    for i in range(n):
        row = yy[i]
        if not np.all(np.isfinite(row)):
            continue
        d = row - row.mean()
        k = np.flatnonzero((d[1:-1] > d[:-2]) & (d[1:-1] >= d[2:]) & (d[1:-1] > 0.0)) + 1
        if k.size < 3:
            count[i] = k.size
            continue
        y0, y1, y2 = d[k - 1], d[k], d[k + 1]
        denom = y0 - 2.0 * y1 + y2
        with np.errstate(divide="ignore", invalid="ignore"):
            off = np.where(denom != 0.0, 0.5 * (y0 - y2) / denom, 0.0)
        tp = t[k] + off * h
        ap = y1 - 0.25 * (y0 - y2) * off
        count[i] = k.size
        period[i] = float(np.mean(np.diff(tp)))
        amp[i] = float(np.mean(ap))
        with np.errstate(divide="ignore", invalid="ignore"):
            growth[i] = float((ap[-1] / ap[0]) ** (1.0 / (k.size - 1)))
    return Oscillation(growth, period, amp, count)


@dataclass(frozen=True)
class UltimateSearchResult:
    """Outcome of the simulated ultimate-gain search (Algorithm 1).

    Attributes
    ----------
    kcr : float
        First gain on the grid ``Ks, 2 Ks, ...`` whose response no longer decays.
    tu_s : float
        Oscillation period measured on that response, s.
    kcr_analytic, tu_analytic_s : float
        Routh-Hurwitz / phase-crossover values (:func:`imrac.stability.ultimate_gain`).
    step : float
        The search step ``Ks``.
    growth : float
        Amplitude ratio per period of the detected response.
    candidates : int
        Gains simulated (the loop stops at the first chunk containing the detection).
    gains : dict
        Z-N PID gains from ``(kcr, tu_s)``.
    """

    kcr: float
    tu_s: float
    kcr_analytic: float
    tu_analytic_s: float
    step: float
    growth: float
    candidates: int
    gains: dict[str, float]

    @property
    def agrees(self) -> bool:
        """True when the search lands within one step of the analytic ultimate gain."""
        return bool(abs(self.kcr - self.kcr_analytic) <= self.step * (1 + 1e-9))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "kcr": self.kcr,
            "tu_s": self.tu_s,
            "kcr_analytic": self.kcr_analytic,
            "tu_analytic_s": self.tu_analytic_s,
            "search_step": self.step,
            "growth_per_period": self.growth,
            "candidates": self.candidates,
            "agrees_within_step": self.agrees,
            "gains": self.gains,
        }


def ultimate_gain_search(
    plant: object,
    *,
    step: float = 0.01,
    k_max: float = 1000.0,
    t_end: float | None = None,
    dt: float = 1e-3,
    tolerance: float = 1e-4,
    skip_s: float | None = None,
    chunk: int = 256,
) -> UltimateSearchResult:
    """Simulated Z-N ultimate-gain search (2019 Algorithm 1) on one plant.

    P-only loop ``u = Ku e``; ``Ku = Ks, 2 Ks, ...``.  Each candidate's unit-step response
    (continuous loop, exact at the samples) is analysed with :func:`measure_oscillation` after
    ``skip_s``; the first candidate whose amplitude ratio per period is at least
    ``1 - tolerance`` ("neither decaying beyond the tolerance") is ``Kcr``, and its measured
    period is ``Tu``.  Candidates are simulated in batches of ``chunk`` in increasing order,
    stopping at the first batch that contains the detection, which is the same answer as the
    sequential loop of Algorithm 1.

    Parameters
    ----------
    plant : plant
    step : float
        ``Ks`` (V/rad).
    k_max : float
        Give up above this gain.
    t_end, dt : float
        Horizon and sample period of each simulated response, s.  Default horizon: 5 s or
        25 periods of the plant's phase-crossover oscillation, whichever is longer (the
        detection needs several whole cycles).  ``dt`` must resolve that period (at least
        20 samples per period), or the measured period aliases.
    tolerance : float
        Accepted decay per period.
    skip_s : float
        Transient ignored before measuring (default: a tenth of the horizon).
    chunk : int
        Candidates per engine call.

    Returns
    -------
    UltimateSearchResult
    """
    if not (np.isfinite(step) and step > 0):
        raise TuningError(f"search step Ks must be positive, got {step!r}")
    if not (np.isfinite(k_max) and k_max > step):
        raise TuningError(f"k_max must exceed the step, got {k_max!r}")
    if not 0 < tolerance < 1:
        raise TuningError(f"tolerance must be in (0, 1), got {tolerance!r}")
    batch = as_plant_batch(plant)
    if batch.size != 1:
        raise TuningError("the ultimate-gain search works on one plant at a time")
    ku, tu, _ = ultimate_gain(batch.num[0], batch.den[0])
    period_hint = float(tu) if np.isfinite(tu) else 1.0
    if dt > period_hint / 20:
        raise TuningError(
            f"dt = {dt:g} s cannot resolve an oscillation of period ~{period_hint:.3g} s "
            f"(needs dt <= {period_hint / 20:.3g} s)"
        )
    horizon = max(5.0, 25.0 * period_hint) if t_end is None else t_end
    skip = horizon / 10 if skip_s is None else skip_s
    if horizon / dt > 2_000_000:
        raise TuningError(
            f"a {horizon:g} s horizon at dt = {dt:g} s is {horizon / dt:.3g} samples per "
            "candidate; use a larger dt"
        )
    times = sample_times(horizon, dt)
    n_total = int(np.floor(k_max / step))
    for start in range(1, n_total + 1, chunk):
        ks = step * np.arange(start, min(start + chunk, n_total + 1), dtype=np.float64)
        loop = ClosedLoop(batch, PD(ks, 0.0))
        y = loop.step_outputs(times)
        osc = measure_oscillation(times, y, skip_s=skip)
        with np.errstate(invalid="ignore"):
            # Round-off ripple on a settled, non-oscillating response also has "peaks":
            # an oscillation must swing by a visible fraction of the response.
            scale = np.max(np.abs(y), axis=1)
            visible = osc.amplitude > 1e-3 * scale
        hit = np.flatnonzero(
            (osc.n_peaks >= 3) & visible & (osc.growth >= 1.0 - tolerance)
            | ~np.all(np.isfinite(y), axis=1)
        )
        if hit.size:
            i = int(hit[0])
            kcr = float(ks[i])
            tu_meas = float(osc.period_s[i])
            if np.isfinite(osc.growth[i]) and osc.growth[i] > 1.0 + 100 * tolerance:
                # Not a threshold crossing: the candidates below were undetectable (too few
                # cycles in the window), so the first one seen is already far past Ku.
                raise TuningError(
                    f"the first oscillation detected (Ku = {float(ks[i]):g}) already grows by "
                    f"{float(osc.growth[i]):.3g} per period; use a longer horizon or a smaller step"
                )
            if not np.isfinite(tu_meas):
                raise TuningError(
                    f"the loop diverged at Ku = {kcr:g} before an oscillation could be measured; "
                    "use a smaller step or a longer horizon"
                )
            return UltimateSearchResult(
                kcr=kcr,
                tu_s=tu_meas,
                kcr_analytic=float(ku),
                tu_analytic_s=float(tu),
                step=float(step),
                growth=float(osc.growth[i]),
                candidates=start + ks.size - 1,
                gains=zn_pid_gains(kcr, tu_meas),
            )
    raise TuningError(f"no sustained oscillation up to Ku = {k_max:g}")


class RelayState(NamedTuple):
    """Relay output sign (+1 or -1) held between switchings."""

    sign: FloatArray


@dataclass(frozen=True)
class RelayController:
    """Relay with hysteresis: ``u = bias + d`` while ``e > h``, ``bias - d`` while ``e < -h``,
    unchanged in between.  Same explicit-state interface as every controller.

    Parameters
    ----------
    amplitude_v : float
        Relay amplitude ``d`` in V.
    hysteresis_rad : float
        Half-width ``h`` of the dead band in rad (rejects encoder noise chatter).
    bias_v : float
        Constant offset in V (e.g. the voltage holding a non-hanging posture).
    dt : float
        Control period in s.
    """

    amplitude_v: float = 1.0
    hysteresis_rad: float = 0.0
    bias_v: float = 0.0
    dt: float = 1e-3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.amplitude_v) and self.amplitude_v > 0):
            raise TuningError(f"relay amplitude must be positive, got {self.amplitude_v!r}")
        if not (np.isfinite(self.hysteresis_rad) and self.hysteresis_rad >= 0):
            raise TuningError(f"relay hysteresis must be >= 0, got {self.hysteresis_rad!r}")
        check_period(self.dt, TuningError)

    def initial_state(self, shape: tuple[int, ...]) -> RelayState:
        """Start pushing in the positive direction."""
        return RelayState(np.ones(shape))

    def step(
        self, state: RelayState, reference: FloatArray, measurement: FloatArray
    ) -> tuple[FloatArray, RelayState]:
        """One control period."""
        e = np.asarray(reference, dtype=float) - np.asarray(measurement, dtype=float)
        sign = np.where(
            e > self.hysteresis_rad, 1.0, np.where(e < -self.hysteresis_rad, -1.0, state.sign)
        )
        return self.bias_v + self.amplitude_v * sign, RelayState(sign)


@dataclass(frozen=True)
class RelayResult:
    """Outcome of a relay experiment.

    Attributes
    ----------
    ku : float
        Ultimate-gain estimate ``|U1| / |Y1|`` from the fundamental Fourier components of
        relay output and joint angle over whole cycles (exact for the frequency-response point
        the cycle sits at; the classic ``4 d / (pi a)`` is in ``ku_describing_function``).
    tu_s : float
        Limit-cycle period, s.
    phase_deg : float
        Measured phase of ``Y1 / U1``; -180 deg at the true ultimate frequency.
    ku_describing_function : float
        ``4 d / (pi sqrt(a^2 - h^2))`` from the peak amplitude ``a``.
    amplitude_v : float
        Relay amplitude used (chosen automatically when not given).
    amplitude_rad : float
        Limit-cycle amplitude ``a`` of the joint angle, rad.
    max_angle_rad : float
        Largest deviation from the reference during the experiment.
    cycles : int
        Cycles measured.
    ku_analytic, tu_analytic_s : float
        Exact values (NaN when the plant is not a known linear model).
    gains : dict
        Z-N PID gains from ``(ku, tu_s)``.
    """

    ku: float
    tu_s: float
    phase_deg: float
    ku_describing_function: float
    amplitude_v: float
    amplitude_rad: float
    max_angle_rad: float
    cycles: int
    ku_analytic: float
    tu_analytic_s: float
    gains: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "kcr": self.ku,
            "tu_s": self.tu_s,
            "phase_deg": self.phase_deg,
            "kcr_describing_function": self.ku_describing_function,
            "relay_amplitude_v": self.amplitude_v,
            "amplitude_rad": self.amplitude_rad,
            "max_angle_rad": self.max_angle_rad,
            "cycles": self.cycles,
            "kcr_analytic": self.ku_analytic,
            "tu_analytic_s": self.tu_analytic_s,
            "gains": self.gains,
        }


def _relay_run(
    stepper: PlantStepper,
    amplitude_v: float,
    hysteresis_rad: float,
    duration_s: float,
    reference_rad: float,
    max_angle_rad: float,
    sensor: SensorChain | None,
    rng: np.random.Generator | None,
) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    ctrl = RelayController(amplitude_v, hysteresis_rad, 0.0, stepper.dt)
    times = sample_times(duration_s, stepper.dt)
    rec = simulate_loop(
        stepper,
        ctrl,
        np.full(times.size, reference_rad),
        batch=1,
        actuator=ActuatorChain(pwm_bits=None),
        sensor=sensor,
        rng=rng,
    )
    y = rec.angle[:, 0, 0]
    dev = float(np.max(np.abs(y - reference_rad)))
    if dev > max_angle_rad:
        raise TuningError(
            f"relay drove the joint {dev:.3f} rad from the reference (limit {max_angle_rad:g}); "
            "lower the relay amplitude"
        )
    return times, y, rec.voltage[:, 0, 0], dev


def relay_autotune(
    plant: object,
    *,
    amplitude_v: float | None = None,
    target_amplitude_rad: float = 0.05,
    hysteresis_rad: float = 0.0,
    duration_s: float | None = None,
    dt: float = 1e-3,
    max_angle_rad: float = 0.35,
    reference_rad: float = 0.0,
    sensor: SensorChain | None = None,
    rng: np.random.Generator | None = None,
) -> RelayResult:
    """Åström-Hägglund relay experiment on a plant (simulated through the sampled loop).

    ``plant`` is a joint model (then it runs as an exact ZOH plant and the analytic ultimate
    gain is reported beside the estimate) or any :class:`~imrac.sim.PlantStepper` with one
    joint (e.g. the nonlinear leg in range-of-motion mode; later the hardware device).  The
    second half of the run is analysed, where the limit cycle has settled.

    Parameters
    ----------
    amplitude_v : float, optional
        Relay amplitude in V.  Default: a short probe at 0.1 V measures the cycle, then the
        amplitude is scaled so the joint swings about ``target_amplitude_rad``.
    target_amplitude_rad : float
        Wanted limit-cycle amplitude when the relay amplitude is automatic (0.05 rad, ~3 deg).
    hysteresis_rad : float
        Relay dead band (set it above the encoder resolution and noise on hardware).
    duration_s, dt : float
        Experiment length and control period, s.  Default length: 10 s, or 40 periods of the
        plant's phase-crossover oscillation when that is longer (known for a joint model).
    max_angle_rad : float
        Safety limit: the experiment is refused if the joint leaves
        ``reference ± max_angle_rad`` (the real-time safety layer enforces the same).
    reference_rad : float
        Angle the relay oscillates around.
    sensor : SensorChain, optional
        Encoder, noise, delay between joint and relay.
    rng : numpy.random.Generator, optional
        For sensor noise.

    Returns
    -------
    RelayResult

    Notes
    -----
    On the papers' joint models the phase of G stays within about 1 deg of -180 deg over a wide
    band around the ultimate frequency (the two slow mechanical poles already give nearly
    -180 deg; the fast electrical pole adds only a few degrees).  The relay cycle therefore sits
    measurably below the ultimate frequency (sampling delay and harmonics shift it by a
    fraction of a degree), and because ``|G|`` falls like ``1/w^2`` there, ``Ku`` comes out
    10-25 % low.  The Fourier estimate is exact for the point the cycle sits at; the bias is
    the plant's ill-conditioned phase crossover, and is reported, not hidden.
    """
    if duration_s is not None and not (np.isfinite(duration_s) and duration_s > 0):
        raise TuningError(f"relay duration must be positive, got {duration_s!r}")
    if not (np.isfinite(target_amplitude_rad) and 0 < target_amplitude_rad < max_angle_rad):
        raise TuningError("target amplitude must be positive and below max_angle_rad")
    if isinstance(plant, PlantStepper) and not hasattr(plant, "num"):
        stepper: PlantStepper = plant
        ku_a = tu_a = float("nan")
    else:
        batch = as_plant_batch(plant)
        if batch.size != 1:
            raise TuningError("the relay experiment runs on one plant at a time")
        stepper = ZOHPlant(batch, dt)
        ku, tu, _ = ultimate_gain(batch.num[0], batch.den[0])
        ku_a, tu_a = float(ku), float(tu)
        if np.isfinite(tu_a) and dt > tu_a / 20:
            raise TuningError(
                f"dt = {dt:g} s cannot resolve the relay cycle (period ~{tu_a:.3g} s; "
                f"needs dt <= {tu_a / 20:.3g} s)"
            )
    if duration_s is None:
        duration_s = max(10.0, 40.0 * tu_a) if np.isfinite(tu_a) else 10.0
    if stepper.n_joints != 1:
        raise TuningError("the relay experiment drives one joint; lock the others")
    if amplitude_v is None:
        probe = 0.1
        t, y, _, _ = _relay_run(
            stepper,
            probe,
            hysteresis_rad,
            duration_s / 2,
            reference_rad,
            max_angle_rad,
            sensor,
            rng,
        )
        a0 = measure_oscillation(t, y, skip_s=duration_s / 4).amplitude[0]
        if not (np.isfinite(a0) and a0 > 0):
            raise TuningError("the 0.1 V relay probe produced no limit cycle")
        amplitude_v = float(min(SUPPLY_V, probe * target_amplitude_rad / a0))
    times, y, u, dev = _relay_run(
        stepper, amplitude_v, hysteresis_rad, duration_s, reference_rad, max_angle_rad, sensor, rng
    )
    osc = measure_oscillation(times, y, skip_s=duration_s / 2)
    if osc.n_peaks[0] < 3 or not np.isfinite(osc.period_s[0]):
        raise TuningError("no limit cycle developed; raise the amplitude or the duration")
    a = float(osc.amplitude[0])
    if a <= hysteresis_rad:
        raise TuningError("limit cycle smaller than the hysteresis; lower the hysteresis")
    # Whole cycles between upward relay switchings in the second half.
    up = np.flatnonzero((u[1:] > 0) & (u[:-1] <= 0)) + 1
    up = up[times[up] >= duration_s / 2]
    if up.size < 3:
        raise TuningError("too few relay cycles; lengthen the experiment")
    i0, i1 = int(up[0]), int(up[-1])
    period = float((times[i1] - times[i0]) / (up.size - 1))
    w = 2.0 * np.pi / period
    ph = np.exp(-1j * w * times[i0:i1])
    g = complex(np.sum((y[i0:i1] - reference_rad) * ph) / np.sum(u[i0:i1] * ph))
    ku_est = 1.0 / abs(g)
    ku_df = 4.0 * amplitude_v / (np.pi * np.sqrt(a * a - hysteresis_rad**2))
    return RelayResult(
        ku=float(ku_est),
        tu_s=period,
        phase_deg=float(np.degrees(np.angle(g))),
        ku_describing_function=float(ku_df),
        amplitude_v=float(amplitude_v),
        amplitude_rad=a,
        max_angle_rad=dev,
        cycles=int(up.size - 1),
        ku_analytic=ku_a,
        tu_analytic_s=tu_a,
        gains=zn_pid_gains(float(ku_est), period),
    )
