"""``imrac design``: IMRAC gains that are optimal for the loop that actually runs.

The 2023 paper's idea is *optimal initialisation*: tune the PD gains by GA/PSO on ITAE, then
start the MIT rule from them.  Its printed gains were optimal for the ideal continuous loop;
as a 1 kHz sampled loop with a one-sample sensor delay they are unstable (``imrac
reproduce``).  This module redoes the initialisation for the loop as deployed on the user's
models — and designs the adaptation too, which the papers leave out.

Objective of one candidate (hip and knee gains together; the search runs over ``log10`` of
every gain, so the box spans decades):

``J = walk + W_STEP * step + infeasible``

- ``walk``: worst case, over the nominal *nonlinear* virtual leg (with the seeded interaction
  torque of the walking experiments, ``disturbance_nm``) (gravity, coupling, both
  joints walking together) and the linearisations of ``n_perturbed`` legs whose 19 physical
  parameters are scaled by seeded log-uniform factors within ``±perturb``, of the mean over
  the joints of ``RMS(e_j) / RMS(r_j)`` over ``strides`` strides of the walking reference at
  ``amplitude`` (the linearisations, with the nominal models, also at ``fast_stride_s``: one
  walking speed must not decide the gains; the worst cases of the two walks are averaged) —
  through every stage of the chain: ZOH at the
  run rate, ±v_max saturation, 8-bit PWM, encoder quantisation, measurement noise (common
  random numbers: the same seed for every candidate), the one-sample delay, the derivative
  filter.
- ``step``: the papers' criterion, ITAE of a unit step, on the saturated sampled loop of
  each nominal joint model over ``step_t_end_s`` (mean over the joints).
- ``infeasible``: 10 plus the violation when a constraint fails: linear sampled-loop poles
  inside ``|z| <= pole_radius``, gain margin ``>= min_gain_margin``, phase margin
  ``>= min_phase_margin_deg`` (both of the sampled loop with delay and filter, nominal
  models), saturated share of the walk ``<= max_saturated`` on every plant; divergence 1e3.

If the optimum lies on a bound of the search box, the box is widened by a decade on that side
and the search is repeated (``max_widen`` times); if it still lies there, the result says so.

Adaptation rates: with the designed gains the reference model is the designed loop itself
(ideal continuous ``C G / (1 + C G)`` on the nominal model), so the MIT rule only acts where
the real plant departs from the nominal one.  The rates are ``c * gains`` for ``c`` on a
grid; each is walked for ``adapt_duration_s`` on the nominal nonlinear leg and on
``n_perturbed`` perturbed nonlinear legs.  Admissible: never diverges, saturates at most
``max_saturated``, ends with gains whose sampled loop is stable.  Chosen: the admissible
``c > 0`` with the lowest worst-case walk error if it beats the fixed gains (``c = 0``);
else the largest admissible ``c > 0`` within :data:`RATE_TOLERANCE` of the fixed gains'
error (adaptation kept at no measurable cost); else ``c = 0``.  The figures say which
(``adaptation_helps``).
"""

from __future__ import annotations

import datetime
import itertools
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..adaptive._mit import MITPD2023, MITPID2019, AdaptiveOptions
from ..adaptive._reference import ReferenceModel
from ..control._pid import PD, PID
from ..defaults import MAX_AMPLITUDE, MIN_DESIGN_AMPLITUDE, SUPPLY_V
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._joint import JointModel
from ..plants._leg import PHYSICAL_PARAMETERS, LegModel, scale_leg, virtual_leg
from ..sim._sampled import ZOHPlant
from ..sim._stats import leg_tracking_stats, tracking_stats
from ..sim._step import sampled_loop_margins, sampled_loop_poles
from ..trajectories import gait_reference
from ..tuning._objective import Bounds, StepObjective
from ..tuning._optimise import GAOptions, PSOOptions, differential_evolution, ga, pso
from ._spec import JOINTS, ControllerSpec, JointSpec, SpecError, models_digest

FloatArray = NDArray[np.float64]

__all__ = [
    "DESIGN_METHODS",
    "DesignError",
    "DesignResult",
    "DesignSettings",
    "closed_loop_model",
    "design_controller",
    "fixed_gains",
]

DESIGN_METHODS: tuple[str, ...] = ("pso", "ga", "de")
# Weight of the step ITAE beside the walk's normalised RMS: a well-damped fast joint has a
# unit-step ITAE (2 s) of ~0.05-0.2 and a walk error ratio of ~0.01-0.05, so at 0.1 the step
# term breaks ties between loops that walk alike in favour of the better-damped one without
# overruling the walk.
W_STEP = 0.1
INFEASIBLE = 10.0
DIVERGED = 1e3
RATE_GRID: tuple[float, ...] = (0.0, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
# log10 search boxes (the papers print none for the sampled loop).
_BOX = {
    "pd": (np.array([-1.0, -4.0]), np.array([3.0, 0.0])),
    "pid": (np.array([-1.0, -2.0, -4.0]), np.array([3.0, 3.0, 1.0])),
}
_NAMES = {"pd": ("K", "Lambda"), "pid": ("Kp", "Ki", "Kd")}


@dataclass(frozen=True)
class DesignSettings:
    """What ``imrac design`` optimises for (every field is stored in the provenance).

    Parameters
    ----------
    law : {"pd", "pid"}
        PD gains for the 2023 MIT rule, PID gains for the 2019 one.
    rate_hz : float
        Control rate of the loop that will run.
    method : {"pso", "ga", "de"}
    seed : int
    strides, stride_s, amplitude : walk of the objective (after its one-stride ramp).
    fast_stride_s : a second, faster walk the linearised robustness set also walks (0: none).
    perturb, n_perturbed : robustness set (physical parameters, log-uniform factors).
    encoder_cpr, noise_std_rad, delay_samples, pwm_bits, v_max, derivative_filter_s : the
        chain as deployed.
    pole_radius, min_gain_margin, min_phase_margin_deg, max_saturated : constraints.
    particles, iterations : size of the search (GA: population, generations); ``iterations``
        0 = the law's default, 30 for PD (2 genes per joint), 60 for PID (3 genes per joint,
        whose feasible set under ``|z| <= 0.99`` is narrow: the integral pole).
    adapt_duration_s : walk over which the adaptation rates are chosen.
    disturbance_nm : peak interaction torque during that walk (:func:`interaction_torque`).
    max_widen : how often a bound the optimum sits on is widened.
    max_restarts : fresh searches when no candidate met the constraints.
    """

    law: str = "pd"
    rate_hz: float = 1000.0
    method: str = "pso"
    seed: int = 0
    strides: int = 3
    stride_s: float = 2.5
    fast_stride_s: float = 1.1
    amplitude: float = 1.0
    perturb: float = 0.2
    n_perturbed: int = 8
    encoder_cpr: int = 8192
    noise_std_rad: float = 2e-4
    delay_samples: int = 1
    pwm_bits: int = 8
    v_max: float = SUPPLY_V
    derivative_filter_s: float = 2e-3
    pole_radius: float = 0.99
    min_gain_margin: float = 2.0
    min_phase_margin_deg: float = 30.0
    max_saturated: float = 0.05
    step_t_end_s: float = 2.0
    particles: int = 20
    iterations: int = 0
    adapt_duration_s: float = 78.0
    disturbance_nm: float = 0.5
    max_widen: int = 2
    max_restarts: int = 3

    def __post_init__(self) -> None:
        if self.law not in _NAMES:
            raise SpecError(f"law must be pd or pid, got {self.law!r}")
        if self.method not in DESIGN_METHODS:
            raise SpecError(
                f"method must be one of {', '.join(DESIGN_METHODS)}, got {self.method!r}"
            )
        checks: list[tuple[str, float, float, float]] = [
            ("rate_hz", self.rate_hz, 50.0, 20_000.0),
            ("stride_s", self.stride_s, 0.5, 10.0),
            ("fast_stride_s", self.fast_stride_s, 0.0, 10.0),
            ("amplitude", self.amplitude, MIN_DESIGN_AMPLITUDE, MAX_AMPLITUDE),
            ("perturb", self.perturb, 0.0, 0.9),
            ("noise_std_rad", self.noise_std_rad, 0.0, 0.1),
            ("v_max", self.v_max, 0.1, 48.0),
            ("derivative_filter_s", self.derivative_filter_s, 0.0, 1.0),
            ("pole_radius", self.pole_radius, 0.5, 1.0),
            ("min_gain_margin", self.min_gain_margin, 1.0, 100.0),
            ("min_phase_margin_deg", self.min_phase_margin_deg, 0.0, 90.0),
            ("max_saturated", self.max_saturated, 0.0, 1.0),
            ("step_t_end_s", self.step_t_end_s, 0.1, 60.0),
            ("adapt_duration_s", self.adapt_duration_s, 1.0, 3600.0),
            ("disturbance_nm", self.disturbance_nm, 0.0, 50.0),
        ]
        for name, v, lo, hi in checks:
            if not (math.isfinite(v) and lo <= v <= hi):
                raise SpecError(f"{name} must be in [{lo:g}, {hi:g}], got {v!r}")
        ints = [
            ("seed", self.seed, 0, 2**63 - 1),
            ("strides", self.strides, 1, 40),
            ("n_perturbed", self.n_perturbed, 0, 200),
            ("encoder_cpr", self.encoder_cpr, 0, 2**24),
            ("delay_samples", self.delay_samples, 0, 50),
            ("pwm_bits", self.pwm_bits, 1, 16),
            ("particles", self.particles, 4, 1000),
            ("iterations", self.iterations, 0, 1000),
            ("max_widen", self.max_widen, 0, 5),
            ("max_restarts", self.max_restarts, 0, 10),
        ]
        for name, v, lo, hi in ints:
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise SpecError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}")

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate_hz

    @property
    def n_iterations(self) -> int:
        """Iterations of each search (``iterations``, or the law's default)."""
        return self.iterations or (30 if self.law == "pd" else 60)

    def chain(self) -> tuple[ActuatorChain, SensorChain]:
        """The actuator and sensor chain as deployed."""
        return (
            ActuatorChain(v_max=self.v_max, pwm_bits=self.pwm_bits),
            SensorChain(counts_per_rev=self.encoder_cpr or None,
                        noise_std_rad=self.noise_std_rad, delay_samples=self.delay_samples),
        )  # fmt: skip


class DesignError(SpecError):
    """The design found no controller that meets its constraints."""


@dataclass(frozen=True)
class DesignResult:
    """Outcome of :func:`design_controller`.

    Attributes
    ----------
    spec : ControllerSpec
        The adaptive controller (IMRAC) with designed gains, reference model and rates.
    figures : dict
        Per joint: gains, poles, margins; walk figures of the fixed gains and of IMRAC on
        every plant of the robustness set; the rate grid's scores; search history.
    history : ndarray
        Best objective after each generation/iteration (all search rounds).
    """

    spec: ControllerSpec
    figures: dict[str, Any]
    history: FloatArray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``imrac design --json``)."""
        return {"controller": self.spec.to_dict(), "figures": self.figures}


def interaction_torque(n: int, dt: float, stride_s: float, amplitude_nm: float, seed: int
                       ) -> FloatArray:  # fmt: skip
    """Human-robot interaction torque (n, 2), N m: per joint a seeded multi-sine at the stride
    frequency and its first two harmonics (amplitudes 1, 1/2, 1/3, random phases), scaled to
    peak ``amplitude_nm``.  The walking experiments and the design's rate grid meet the same
    disturbance."""
    rng = np.random.default_rng([seed, 1])
    t = np.arange(n) * dt
    w = 2 * np.pi / stride_s
    tau = np.zeros((n, 2))
    for j in range(2):
        for h in (1, 2, 3):
            tau[:, j] += np.sin(h * w * t + rng.uniform(0, 2 * np.pi)) / h
        tau[:, j] *= amplitude_nm / max(1e-12, float(np.max(np.abs(tau[:, j]))))
    return tau


def fixed_gains(spec: ControllerSpec, name: str = "pd") -> ControllerSpec:
    """The same initial gains held fixed (``pd``/``pid`` law, no adaptation)."""
    law = "pd" if spec.kind == "pd" else "pid"
    joints = {j: JointSpec(dict(spec.joints[j].gains)) for j in JOINTS}
    return ControllerSpec(
        law=law, rate_hz=spec.rate_hz, joints=joints, models=spec.models,
        derivative_filter_s=spec.derivative_filter_s, v_max=spec.v_max, name=name,
        provenance={**spec.provenance, "fixed_from": spec.name or "design"},
    )  # fmt: skip


# --------------------------------------------------------------------------- the pieces


def _controller(kind: str, g: FloatArray, s: DesignSettings, repeat: int = 1) -> PD | PID:
    """Batched fixed controller of gains ``g`` (n, d), each row repeated ``repeat`` times."""
    gg = np.repeat(g, repeat, axis=0)
    kw: dict[str, Any] = {
        "dt": s.dt,
        "derivative_filter_s": s.derivative_filter_s,
        "u_max": s.v_max,
    }
    if kind == "pd":
        return PD(gg[:, 0], gg[:, 1], **kw)
    return PID(gg[:, 0], gg[:, 1], gg[:, 2], **kw)


def closed_loop_model(
    kind: str, model: JointModel, gains: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Ideal continuous ``C G / (1 + C G)`` of the nominal model with ``gains`` (num, den):
    the designed loop as the adaptive law's reference model."""
    b = float(model.b)
    a = np.array(model.den, dtype=float)
    if kind == "pd":
        k, lam = float(gains[0]), float(gains[1])
        num = b * np.array([k * lam, k])
        den = a.copy()
        den[-2:] += num
        return num, den
    kp, ki, kd = (float(v) for v in gains)
    num = b * np.array([kd, kp, ki])
    den = np.concatenate([a, [0.0]])
    den[-3:] += num
    return num, den


class _Problem:
    """Everything the objective needs, built once per design."""

    def __init__(self, models: Mapping[str, JointModel], s: DesignSettings) -> None:
        self.s = s
        self.kind: Literal["pd", "pid"] = "pd" if s.law == "pd" else "pid"
        self.models = {j: models[j] for j in JOINTS}
        self.names = _NAMES[s.law]
        self.d = len(self.names)
        self.actuator, self.sensor = s.chain()
        nominal = virtual_leg(self.models["hip"], self.models["knee"])
        rng = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(1,)))
        lo, hi = math.log(1 - s.perturb), math.log(1 + s.perturb)
        self.factors = np.exp(rng.uniform(lo, hi, size=(s.n_perturbed, len(PHYSICAL_PARAMETERS))))
        self.perturbed_params = [scale_leg(nominal, f) for f in self.factors]
        self.leg = LegModel(nominal)
        self.perturbed_legs = [LegModel(p) for p in self.perturbed_params]
        self.lin = {
            "hip": [self.models["hip"]] + [p.joint_model("hip") for p in self.perturbed_params],
            "knee": [self.models["knee"]] + [p.joint_model("knee") for p in self.perturbed_params],
        }
        walk = gait_reference(
            stride_s=s.stride_s, amplitude=s.amplitude, duration_s=(s.strides + 1) * s.stride_s,
            dt=s.dt,
        )  # fmt: skip
        self.ref = walk.angles_rad
        self.ref_rms = np.sqrt(np.mean(self.ref**2, axis=0))
        self.tau = interaction_torque(self.ref.shape[0], s.dt, s.stride_s, s.disturbance_nm,
                                      s.seed)  # fmt: skip
        self.lin_walks = [(self.ref, self.ref_rms)]
        if s.fast_stride_s > 0:
            fast = gait_reference(
                stride_s=s.fast_stride_s, amplitude=s.amplitude,
                duration_s=(s.strides + 1) * s.fast_stride_s, dt=s.dt,
            ).angles_rad  # fmt: skip
            self.lin_walks.append((fast, np.sqrt(np.mean(fast**2, axis=0))))
        self.step = {
            j: StepObjective(self.models[j], self.kind, t_end=s.step_t_end_s, dt=s.dt,
                             saturate=True, v_max=s.v_max)
            for j in JOINTS
        }  # fmt: skip
        self.evaluations = 0

    def split(self, P: FloatArray) -> dict[str, FloatArray]:
        """Genes (n, 2d) in log10 -> gains per joint (n, d)."""
        G = 10.0 ** np.asarray(P, dtype=float)
        return {"hip": G[:, : self.d], "knee": G[:, self.d :]}

    def constraints(self, g: dict[str, FloatArray], n_freq: int = 1500) -> dict[str, Any]:
        """Poles and margins of each joint's linear sampled loop (nominal model)."""
        out: dict[str, Any] = {}
        for j in JOINTS:
            plant = ZOHPlant([self.models[j]], self.s.dt)
            ctrl = _controller(self.kind, g[j], self.s)
            radius = np.abs(
                sampled_loop_poles(plant, ctrl, delay_samples=self.s.delay_samples)[:, 0]
            )
            m = sampled_loop_margins(plant, ctrl, delay_samples=self.s.delay_samples, n_freq=n_freq)
            out[j] = {"radius": radius, "gm": m.gain_margin, "pm": m.phase_margin_deg,
                      "wc": m.crossover_rad_s}  # fmt: skip
        return out

    def violation(self, c: dict[str, Any]) -> FloatArray:
        s = self.s
        v = np.zeros(c["hip"]["radius"].size)
        for j in JOINTS:
            cj = c[j]
            v += 100.0 * np.maximum(0.0, cj["radius"] - s.pole_radius)
            v += np.maximum(0.0, s.min_gain_margin - cj["gm"])
            v += np.maximum(0.0, s.min_phase_margin_deg - cj["pm"]) / 30.0
        return v

    def walk(self, g: dict[str, FloatArray], legs: list[LegModel], ref: FloatArray,
             linear: bool = True) -> dict[str, FloatArray]:  # fmt: skip
        """Per candidate (n,) and plant: normalised walk error, saturated share, divergence.

        Plants: ``legs`` (nonlinear, both joints), then (``linear``) the linearised perturbed
        joints one by one."""
        n = g["hip"].shape[0]
        nl = len(legs)
        rng = np.random.default_rng(np.random.SeedSequence(self.s.seed, spawn_key=(2,)))
        st = leg_tracking_stats(
            legs * n, (_controller(self.kind, g["hip"], self.s, nl),
                       _controller(self.kind, g["knee"], self.s, nl)),
            ref, dt=self.s.dt, actuator=self.actuator, sensor=self.sensor, rng=rng,
            torque=self.tau,
        )  # fmt: skip
        err = np.zeros((n, nl))
        sat = np.zeros((n, nl))
        div = st["hip"]["diverged"].reshape(n, nl).copy()
        groups = [nl]  # columns per walk: the session stride first
        for i, j in enumerate(JOINTS):
            err += st[j]["rms"].reshape(n, nl) / self.ref_rms[i] / 2
            sat = np.maximum(sat, st[j]["saturated"].reshape(n, nl))
        if linear:
            # The nominal and perturbed linearised joints, each joint on its own, at the
            # session's stride and at the fast stride (the design must not be tuned to one
            # walking speed only).
            m = len(self.lin["hip"])
            for w, (wref, wrms) in enumerate(self.lin_walks):
                lerr = np.zeros((n, m))
                lsat = np.zeros((n, m))
                ldiv = np.zeros((n, m), dtype=bool)
                for i, j in enumerate(JOINTS):
                    plants = ZOHPlant(self.lin[j] * n, self.s.dt)
                    rng = np.random.default_rng(
                        np.random.SeedSequence(self.s.seed, spawn_key=(3, w, i))
                    )
                    sj = tracking_stats(
                        plants, _controller(self.kind, g[j], self.s, m), wref[:, i],
                        actuator=self.actuator, sensor=self.sensor, rng=rng,
                    )  # fmt: skip
                    lerr += sj["rms"].reshape(n, m) / wrms[i] / 2
                    lsat = np.maximum(lsat, sj["saturated"].reshape(n, m))
                    ldiv |= sj["diverged"].reshape(n, m)
                err = np.concatenate([err, lerr], axis=1)
                sat = np.concatenate([sat, lsat], axis=1)
                div = np.concatenate([div, ldiv], axis=1)
                if w == 0:
                    groups[0] += m
                else:
                    groups.append(m)
        return {"err": err, "saturated": sat, "diverged": div, "groups": groups}

    def __call__(self, P: FloatArray) -> FloatArray:
        P = np.atleast_2d(P)
        n = P.shape[0]
        self.evaluations += n
        g = self.split(P)
        with np.errstate(all="ignore"):
            v = self.violation(self.constraints(g))
        J = np.full(n, INFEASIBLE) + v
        ok = np.nonzero(v == 0)[0]
        if ok.size:
            gk = {j: g[j][ok] for j in JOINTS}
            with np.errstate(all="ignore"):
                w = self.walk(gk, [self.leg], self.ref)
                step = sum(self.step[j](gk[j]) for j in JOINTS) / 2
            e = np.where(w["diverged"], np.inf, w["err"])
            # Worst case over the plants of each walk, averaged over the walks (speeds).
            edges = np.cumsum([0, *w["groups"]])
            worst = np.mean(
                [np.max(e[:, a:b], axis=1) for a, b in itertools.pairwise(edges)],
                axis=0,
            )
            sat_excess = np.maximum(0.0, np.max(w["saturated"], axis=1) - self.s.max_saturated)
            Jok = worst + W_STEP * step
            Jok = np.where(sat_excess > 0, INFEASIBLE + 10 * sat_excess, Jok)
            Jok = np.where(np.isfinite(worst), Jok, DIVERGED)
            J[ok] = Jok
        return J


def _search(problem: _Problem, box: Bounds, rng: np.random.Generator,
            progress: Callable[[str], None] | None) -> Any:  # fmt: skip
    s = problem.s
    calls = [0]
    total = s.n_iterations + 1

    def f(P: FloatArray) -> FloatArray:
        out = problem(P)
        calls[0] += 1
        if progress is not None:
            progress(
                f"search: {min(calls[0], total)}/{total}, best so far {float(np.min(out)):.4g}"
            )
        return out

    if s.method == "pso":
        return pso(f, box, rng, PSOOptions(particles=s.particles, iterations=s.n_iterations))
    if s.method == "ga":
        return ga(f, box, rng, GAOptions(population=s.particles, generations=s.n_iterations))
    return differential_evolution(
        f, box, rng, popsize=max(1, s.particles // box.dim), maxiter=s.n_iterations, polish=False
    )


def _on_bound(x: FloatArray, box: Bounds) -> tuple[list[int], list[int]]:
    tol = 0.01 * box.span
    return (
        [i for i in range(box.dim) if x[i] <= box.lower[i] + tol[i]],
        [i for i in range(box.dim) if x[i] >= box.upper[i] - tol[i]],
    )


def _projection_box(problem: _Problem, g: FloatArray, j: str) -> tuple[FloatArray, FloatArray]:
    """``[g/4, g f]`` with the largest ``f`` in (4, 3, 2, 1.5, 1.25) whose box corners all
    keep the nominal sampled loop stable: where the MIT rule may take the gains."""
    plant = ZOHPlant([problem.models[j]], problem.s.dt)
    d = g.size
    corners = np.array([[(c >> i) & 1 for i in range(d)] for c in range(2**d)], dtype=float)
    for f in (4.0, 3.0, 2.0, 1.5, 1.25):
        lo, hi = g / 4.0, g * f
        pts = lo + corners * (hi - lo)
        r = np.abs(sampled_loop_poles(plant, _controller(problem.kind, pts, problem.s),
                                      delay_samples=problem.s.delay_samples)[:, 0])  # fmt: skip
        if np.all(r < 1.0):
            return lo, hi
    return g * 0.8, g * 1.1


def _adaptive(kind: str, ref: ReferenceModel, g: FloatArray, rates: FloatArray,
              model: JointModel, s: DesignSettings, opts: AdaptiveOptions) -> Any:  # fmt: skip
    kw: dict[str, Any] = {"dt": s.dt, "derivative_filter_s": s.derivative_filter_s,
                          "u_max": s.v_max, "options": opts}  # fmt: skip
    if kind == "pd":
        return MITPD2023(ref, g, rates, **kw)
    return MITPID2019(ref, g, rates, plant=model, **kw)


def _adapt_options(lo: FloatArray, hi: FloatArray) -> dict[str, Any]:
    # Normalised update, a dead zone at the noise/quantisation level, no adaptation while
    # saturated, projection into the stable box; no leakage: it would pull the gains back
    # from what the plant needs (e.g. more stiffness against gravity) towards the nominal.
    return {"normalised": True, "nu": 1.0, "leakage": 0.0, "dead_zone": 1e-3,
            "freeze_on_saturation": True, "lower": lo, "upper": hi}  # fmt: skip


# Adaptation that costs at most this share of the fixed gains' worst-case walk error is kept
# (the controller still follows slow changes of the plant that no design set foresaw).
RATE_TOLERANCE = 0.02


def _choose_rate(grid: list[dict[str, Any]]) -> float:
    """The rate scale ``c``: the admissible one with the lowest worst-case error if it beats
    the fixed gains; otherwise the largest admissible ``c > 0`` within
    :data:`RATE_TOLERANCE` of the fixed gains' error; otherwise 0 (fixed gains)."""
    fixed = grid[0]["worst_error_ratio"]
    ok = [r for r in grid[1:] if r["admissible"]]
    if ok:
        best = min(ok, key=lambda r: r["worst_error_ratio"])
        if best["worst_error_ratio"] < fixed:
            return float(best["c"])
        near = [r for r in ok if r["worst_error_ratio"] <= fixed * (1 + RATE_TOLERANCE)]
        if near:
            return float(max(r["c"] for r in near))
    return 0.0


def design_controller(
    models: Mapping[str, JointModel],
    settings: DesignSettings | None = None,
    *,
    name: str = "imrac",
    version: str = "",
    progress: Callable[[str], None] | None = None,
) -> DesignResult:
    """Design IMRAC for the joint models ``models`` (``{"hip", "knee"}``) on the loop that
    runs (module docstring): initial gains by GA/PSO/DE under constraints, the designed loop
    as the reference model, adaptation rates from a grid.

    Examples
    --------
    >>> from imrac.plants import preset_family
    >>> r = design_controller(preset_family("amiri2023"),
    ...                       DesignSettings(iterations=4, particles=8, n_perturbed=1,
    ...                                      adapt_duration_s=2.0))
    >>> r.spec.law, sorted(r.spec.joints)
    ('mit-pd-2023', ['hip', 'knee'])
    """
    s = settings or DesignSettings()
    t0 = time.perf_counter()
    problem = _Problem(models, s)
    rng = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(0,)))
    lo, hi = _BOX[s.law]
    lower, upper = np.tile(lo, 2), np.tile(hi, 2)
    names = [f"{j}.{n}" for j in JOINTS for n in problem.names]
    history: list[float] = []
    widened: list[str] = []
    res: Any = None
    best: Any = None
    best_box: Bounds | None = None
    restarts = 0
    for _round in range(s.max_widen + 1 + s.max_restarts):
        box = Bounds(lower.copy(), upper.copy(), tuple(names))
        res = _search(problem, box, rng, progress)
        history.extend(float(v) for v in res.history)
        if best is None or res.fun < best.fun:
            best, best_box = res, box
        at_lo, at_hi = _on_bound(res.x, box)
        if res.fun >= INFEASIBLE and restarts < s.max_restarts:
            # No candidate met the constraints: the feasible set can be narrow (a PID's
            # integral pole against |z| <= 0.99); a fresh swarm from the next seed.
            restarts += 1
            if progress is not None:
                progress(f"no feasible candidate yet: new search ({restarts}/{s.max_restarts})")
            continue
        if not (at_lo or at_hi) or len(widened) >= 2 * s.max_widen * len(names):
            break
        if _round >= s.max_widen + restarts:
            break
        for i in at_lo:
            lower[i] -= 1.0
            widened.append(f"{names[i]} lower to 1e{lower[i]:g}")
        for i in at_hi:
            upper[i] += 1.0
            widened.append(f"{names[i]} upper to 1e{upper[i]:g}")
        if progress is not None:
            progress(f"optimum on a bound: widened ({', '.join(widened[-len(at_lo + at_hi) :])})")
    assert best_box is not None
    res, box = best, best_box
    at_lo, at_hi = _on_bound(res.x, box)
    still = [f"{names[i]}=lower" for i in at_lo] + [f"{names[i]}=upper" for i in at_hi]
    g = problem.split(res.x[None, :])
    gains = {j: g[j][0] for j in JOINTS}
    feasible = bool(res.fun < INFEASIBLE)
    if not feasible:
        raise DesignError(
            f"no {s.law.upper()} gains met the constraints (|z| <= {s.pole_radius:g}, gain "
            f"margin >= {s.min_gain_margin:g}, phase margin >= {s.min_phase_margin_deg:g} deg, "
            f"saturation <= {s.max_saturated:.0%}) after {restarts + 1} searches: check the "
            "joint models, or try another --seed / --method"
        )
    final = problem.constraints({j: gains[j][None, :] for j in JOINTS}, n_freq=4000)
    figures: dict[str, Any] = {
        "objective": float(res.fun),
        "feasible": feasible,
        "evaluations": problem.evaluations,
        "search_box_log10": {
            n: [float(a), float(b)] for n, a, b in zip(names, lower, upper, strict=True)
        },
        "widened": widened,
        "optimum_on_bound": still,
        "joints": {},
    }
    for j in JOINTS:
        c = final[j]
        figures["joints"][j] = {
            "gains": dict(zip(problem.names, map(float, gains[j]), strict=True)),
            "pole_radius": float(c["radius"][0]),
            "gain_margin": float(c["gm"][0]),
            "gain_margin_db": float(20 * np.log10(c["gm"][0])) if np.isfinite(c["gm"][0]) else None,
            "phase_margin_deg": float(c["pm"][0]) if np.isfinite(c["pm"][0]) else None,
            "crossover_rad_s": float(c["wc"][0]) if np.isfinite(c["wc"][0]) else None,
            "step_itae": float(problem.step[j](gains[j][None, :])[0]),
        }
    # ---- adaptation rates on the nominal and perturbed nonlinear legs, long walk
    if progress is not None:
        progress("adaptation rates: walking the rate grid on the nominal and perturbed legs")
    long_ref = gait_reference(stride_s=s.stride_s, amplitude=s.amplitude,
                              duration_s=s.adapt_duration_s, dt=s.dt).angles_rad  # fmt: skip
    long_rms = np.sqrt(np.mean(long_ref**2, axis=0))
    tau = interaction_torque(long_ref.shape[0], s.dt, s.stride_s, s.disturbance_nm, s.seed)
    legs = [problem.leg, *problem.perturbed_legs]
    refs: dict[str, ReferenceModel] = {}
    refpoly: dict[str, tuple[FloatArray, FloatArray]] = {}
    boxes: dict[str, tuple[FloatArray, FloatArray]] = {}
    for j in JOINTS:
        refpoly[j] = closed_loop_model(s.law, problem.models[j], gains[j])
        refs[j] = ReferenceModel(refpoly[j][0], refpoly[j][1], s.dt)
        boxes[j] = _projection_box(problem, gains[j], j)
    grid: list[dict[str, Any]] = []
    for c in RATE_GRID:
        ctrls = []
        for j in JOINTS:
            opts = AdaptiveOptions(**_adapt_options(*boxes[j]))
            ctrls.append(
                _adaptive(s.law, refs[j], gains[j], c * gains[j], problem.models[j], s, opts)
            )
        rng_w = np.random.default_rng(np.random.SeedSequence(s.seed, spawn_key=(4,)))
        with np.errstate(all="ignore"):
            st = leg_tracking_stats(
                legs,
                (ctrls[0], ctrls[1]),
                long_ref,
                dt=s.dt,
                actuator=problem.actuator,
                sensor=problem.sensor,
                rng=rng_w,
                torque=tau,
            )
        err = sum(st[j]["rms"] / long_rms[i] / 2 for i, j in enumerate(JOINTS))
        sat = np.maximum(st["hip"]["saturated"], st["knee"]["saturated"])
        div = st["hip"]["diverged"]
        stable_end = True
        for j in JOINTS:
            ng = len(problem.names)
            end = st[j]["final_state"][:, :ng]
            r = np.abs(sampled_loop_poles(ZOHPlant([problem.models[j]], s.dt),
                                          _controller(s.law, end, s),
                                          delay_samples=s.delay_samples)[:, 0])  # fmt: skip
            stable_end = stable_end and bool(np.all(r < 1.0))
        ok = bool(not div.any() and np.all(sat <= s.max_saturated) and stable_end)
        grid.append(
            {
                "c": c,
                "admissible": ok,
                "worst_error_ratio": float(np.nanmax(np.where(div, np.inf, err))),
                "nominal_rms_rad": {j: float(st[j]["rms"][0]) for j in JOINTS},
                "worst_rms_rad": {j: float(np.nanmax(st[j]["rms"])) for j in JOINTS},
                "max_saturated": float(np.max(sat)),
                "diverged": int(div.sum()),
                "stable_final_gains": stable_end,
            }
        )
        if progress is not None:
            progress(f"  c = {c:g}: worst error ratio {grid[-1]['worst_error_ratio']:.4g}"
                     f"{'' if ok else ' (not admissible)'}")  # fmt: skip
    c_star = _choose_rate(grid)
    best = next(r for r in grid if r["c"] == c_star)
    figures["rates"] = {"grid": grid, "chosen_c": c_star, "fixed": grid[0], "chosen": best,
                        "adaptation_helps": bool(c_star > 0 and best["worst_error_ratio"]
                                                 < grid[0]["worst_error_ratio"])}  # fmt: skip
    figures["wall_time_s"] = time.perf_counter() - t0
    law = "mit-pd-2023" if s.law == "pd" else "mit-pid-2019"
    joints = {}
    for j in JOINTS:
        nm = problem.names
        lo_b, hi_b = boxes[j]
        joints[j] = JointSpec(
            gains=dict(zip(nm, map(float, gains[j]), strict=True)),
            rates=dict(zip(nm, map(float, c_star * gains[j]), strict=True)),
            reference_num=tuple(map(float, refpoly[j][0])),
            reference_den=tuple(map(float, refpoly[j][1])),
            lower=dict(zip(nm, map(float, lo_b), strict=True)),
            upper=dict(zip(nm, map(float, hi_b), strict=True)),
        )
    spec_opts = {k: v for k, v in _adapt_options(boxes["hip"][0], boxes["hip"][1]).items()
            if k not in ("lower", "upper")}  # fmt: skip
    provenance = {
        "method": s.method,
        "objective": f"walk worst-case normalised RMS + {W_STEP} x step ITAE, constrained "
        "(imrac.experiments._design)",
        "settings": asdict(s),
        "seed": s.seed,
        "models_digest": models_digest(problem.models),
        "imrac_version": version,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "figures": figures,
    }
    spec = ControllerSpec(
        law=law, rate_hz=s.rate_hz, joints=joints,
        models={j: (m.b, m.a1, m.a2, m.a3, m.a4) for j, m in problem.models.items()},
        options=spec_opts, derivative_filter_s=s.derivative_filter_s, v_max=s.v_max, name=name,
        provenance=provenance,
    )  # fmt: skip
    return DesignResult(spec, figures, np.asarray(history))
