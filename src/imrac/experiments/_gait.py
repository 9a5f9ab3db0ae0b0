"""The papers' walking experiments on the virtual exoskeleton (or the identified models alone).

One leg (the papers' exoskeleton is symmetric; the 2023 paper controls one leg), hip and knee,
tracking a walking reference, for each requested controller:

``mrac``      adaptive, gains from zero;
``imrac-zn``  adaptive, gains initialised by Ziegler-Nichols;
``imrac``     adaptive, gains initialised by the optimiser (2023) / Z-N (2019);
``pd``        fixed PD with the IMRAC initial gains (2023) or the Z-N PD mapping (2019);
``pid``       fixed Z-N PID.

The adaptive law follows the plant family: ``amiri2023`` uses the 2023 PD law (eqs 13-25)
with the ``H0 G`` reference model (eq 19); ``amiri2019`` the 2019 MIT-rule PID (eqs 33-48)
with the closed-loop reference model (eq 34).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..adaptive._analysis import FrozenGainAnalysis, frozen_gain_analysis
from ..adaptive._mit import MITPD2023, MITPID2019, AdaptiveOptions
from ..adaptive._reference import (
    AdaptiveError,
    ReferenceModel,
    reference_model_2019,
    reference_model_2023,
)
from ..control._joints import PerJoint
from ..control._pid import PD, PID
from ..metrics._json import json_value
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._joint import JointModel, preset_family
from ..plants._leg import LegModel, virtual_leg
from ..sim._sampled import LinearJoints, LoopRecord, PlantStepper, simulate_loop
from ..stability._margins import ultimate_gain
from ..trajectories import Trajectory, gait_reference
from ..tuning._paper import paper_gains
from ..tuning._zn import zn_pd_gains, zn_pid_gains

FloatArray = NDArray[np.float64]
Truth = Literal["linear", "nonlinear"]
CONTROLLERS: tuple[str, ...] = ("mrac", "imrac-zn", "imrac", "pd", "pid")
JOINTS: tuple[str, str] = ("hip", "knee")
V_MAX = 12.0  # the papers' supply: the actuator chain's saturation

__all__ = [
    "CONTROLLERS",
    "PAPER_INITIAL_GAINS",
    "ExperimentError",
    "GaitExperiment",
    "GaitResult",
    "joint_controllers",
    "parse_controllers",
    "run_gait_experiment",
]

# Printed initial gains.  2023: IMRAC takes the hip from PSO (Table 4) and the knee from GA
# (Table 3), the choice the paper makes after Table 5.  2019: Z-N (Table 2).
PAPER_INITIAL_GAINS: dict[str, dict[str, tuple[float, ...]]] = {
    "amiri2023": {
        "hip": tuple(paper_gains("amiri2023:hip", "PSO").values()),
        "knee": tuple(paper_gains("amiri2023:knee", "GA").values()),
    },
    "amiri2019": {
        "hip": tuple(paper_gains("amiri2019:hip", "Table 2").values()),
        "knee": tuple(paper_gains("amiri2019:knee", "Table 2").values()),
    },
}
# The papers print no adaptation gains; these let MRAC's gains rise visibly within a 78 s walk
# without destabilising the identified models.
DEFAULT_RATES: dict[str, tuple[float, ...]] = {
    "amiri2023": (1.0, 1.0),
    "amiri2019": (50.0, 50.0, 5.0),
}


class ExperimentError(ValueError):
    """Experiment settings that cannot be used."""


@dataclass(frozen=True)
class GaitExperiment:
    """Settings of a walking experiment (defaults: the 2023 experiment on the virtual exo).

    Parameters
    ----------
    family : {"amiri2023", "amiri2019"}
        Joint models and adaptive law.
    truth : {"linear", "nonlinear"}
        ``nonlinear``: the coupled two-link leg whose linearisation equals the joint models,
        with the actuator/sensor chain on.  ``linear``: the identified models alone.
    controllers : sequence of str
        Names from :data:`CONTROLLERS`, run in this order.
    reference : Trajectory, optional
        Default: normal walking (Schwartz 2008, "Free"), ``stride_s``, ``amplitude``,
        ``duration_s``, one-stride start-up ramp.
    initial_gains : dict, optional
        ``{"hip": (...), "knee": (...)}`` for IMRAC (default: the papers' printed gains).
    rates : dict, optional
        Adaptation gains per joint (default :data:`DEFAULT_RATES`; must be >= 0).
    options : AdaptiveOptions
        Robust modifications (off by default, as in the papers).
    reference_model : "2019", "2023" or (num, den), optional
        Reference model of the adaptive controllers: ``"2023"`` (eq 19, ``H0 G``), ``"2019"``
        (eq 34, the PID closed loop with the nominal Z-N gains of the joint), or a user model
        (stable; the 2019 law needs it fourth order).  Default: the family's own.
    encoder_cpr, noise_std_rad, delay_samples : sensor chain (nonlinear truth only)
    disturbance_nm : float
        Amplitude of the human-robot interaction torque (nonlinear truth only): a seeded
        multi-sine at the stride frequency and its first harmonics.
    seed : int
        Seeds noise and disturbance.
    models : dict, optional
        ``{"hip": JointModel, "knee": JointModel}`` replacing the family's presets (either
        key may be left out): identified models for the controllers' reference models, the
        Ziegler-Nichols gains and the virtual leg.
    """

    family: str = "amiri2023"
    truth: Truth = "nonlinear"
    controllers: tuple[str, ...] = ("mrac", "imrac-zn", "imrac")
    reference: Trajectory | None = None
    stride_s: float = 2.5
    amplitude: float = 1.0
    duration_s: float = 78.0
    dt: float = 1e-3
    initial_gains: dict[str, tuple[float, ...]] | None = None
    rates: dict[str, tuple[float, ...]] | None = None
    options: AdaptiveOptions = field(default_factory=AdaptiveOptions)
    reference_model: tuple[tuple[float, ...], tuple[float, ...]] | str | None = None
    encoder_cpr: int = 8192
    noise_std_rad: float = 2e-4
    delay_samples: int = 1
    disturbance_nm: float = 0.5
    seed: int = 0
    models: dict[str, JointModel] | None = None

    def joint_models(self) -> dict[str, JointModel]:
        """``{"hip", "knee"}`` models: the family's presets unless ``models`` replaces one or
        both (e.g. identified ones); the adaptive law and default gains still follow the
        family."""
        out = dict(preset_family(self.family))
        out.update(self.models or {})
        return out

    def __post_init__(self) -> None:
        if self.family not in PAPER_INITIAL_GAINS:
            raise ExperimentError(
                f"unknown plant family {self.family!r}; known: {', '.join(PAPER_INITIAL_GAINS)}"
            )
        if self.truth not in ("linear", "nonlinear"):
            raise ExperimentError(f"truth must be 'linear' or 'nonlinear', got {self.truth!r}")
        if not self.controllers:
            raise ExperimentError("no controller to run")
        for c in self.controllers:
            if c not in CONTROLLERS:
                raise ExperimentError(f"unknown controller {c!r}; known: {', '.join(CONTROLLERS)}")
        if len(set(self.controllers)) != len(self.controllers):
            raise ExperimentError("a controller is listed twice")
        for name in ("stride_s", "duration_s", "dt"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ExperimentError(f"{name} must be positive, got {v!r}")
        if self.seed < 0:
            raise ExperimentError("seed must be a non-negative integer")
        for key, m in (self.models or {}).items():
            if key not in JOINTS or not isinstance(m, JointModel):
                raise ExperimentError(f"models: expected hip/knee JointModels, got {key!r}")
        if isinstance(self.reference_model, str):
            if self.reference_model not in ("2019", "2023"):
                raise ExperimentError(
                    f"reference model must be 2019, 2023 or NUM/DEN, got {self.reference_model!r}"
                )
            if self.reference_model == "2023" and self.family == "amiri2019":
                raise ExperimentError("the 2019 PID law needs a fourth-order reference model")
        elif self.reference_model is not None:
            try:
                ReferenceModel(
                    np.asarray(self.reference_model[0], dtype=float),
                    np.asarray(self.reference_model[1], dtype=float),
                    self.dt,
                )
            except AdaptiveError as exc:
                raise ExperimentError(str(exc)) from None
        n_gains = len(PAPER_INITIAL_GAINS[self.family]["hip"])
        if self.stride_s < 10 * self.dt:
            raise ExperimentError(f"stride_s must be at least 10 dt, got {self.stride_s!r}")
        rates = self.rates or {}
        for joint, r in rates.items():
            if len(tuple(r)) != n_gains:
                raise ExperimentError(
                    f"{joint}: {n_gains} adaptation gains expected for {self.family}, "
                    f"got {len(tuple(r))}"
                )
            if np.any(~np.isfinite(np.asarray(r, dtype=float))) or np.any(np.asarray(r) < 0):
                raise ExperimentError(
                    f"adaptation gains must be finite and >= 0; {joint}: {list(r)}"
                )


@dataclass(frozen=True)
class GaitResult:
    """Outcome of :func:`run_gait_experiment`.

    Attributes
    ----------
    config : GaitExperiment
    reference : Trajectory
    records : dict
        Controller name -> :class:`~imrac.sim.LoopRecord` (angles, voltages, gains...).
    stats : dict
        ``{controller: {joint: {"me", "ae", "rms", "stable"}}}`` in rad (Table 6 layout).
    diverged : list of str
        Controllers for which any joint diverged.
    frozen : dict
        ``{controller: {joint: FrozenGainAnalysis}}`` for the adaptive controllers.
    initial_gains : dict
        ``{controller: {joint: {gain: value}}}`` actually used.
    """

    config: GaitExperiment
    reference: Trajectory
    records: dict[str, LoopRecord]
    stats: dict[str, dict[str, dict[str, Any]]]
    diverged: list[str]
    frozen: dict[str, dict[str, FrozenGainAnalysis]]
    initial_gains: dict[str, dict[str, dict[str, float]]]

    @property
    def max_abs_voltage_v(self) -> float:
        """Largest applied voltage over all controllers and joints."""
        return float(max(np.nanmax(np.abs(r.voltage)) for r in self.records.values()))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``imrac experiment gait --json``)."""
        out: dict[str, Any] = json_value(
            {
                "family": self.config.family,
                "truth": self.config.truth,
                "duration_s": self.config.duration_s,
                "dt_s": self.config.dt,
                "results": self.stats,
                "max_abs_voltage_v": self.max_abs_voltage_v,
                "saturated_share": {
                    c: float(np.mean(np.abs(r.voltage) >= 0.999 * V_MAX))
                    for c, r in self.records.items()
                },
                "diverged": self.diverged,
                "initial_gains": self.initial_gains,
                "frozen_gain_stability": {
                    c: {j: fa.to_dict()["all_stable"] for j, fa in d.items()}
                    for c, d in self.frozen.items()
                },
                "frozen_gain": {
                    c: {j: fa.to_dict() for j, fa in d.items()} for c, d in self.frozen.items()
                },
                "reference": self.reference.description,
            }
        )
        return out


def _ultimate(model: JointModel) -> tuple[float, float]:
    ku, tu, _ = ultimate_gain(model.num, model.den)
    return float(ku), float(tu)


def _joint_controller(
    name: str,
    family: str,
    model: JointModel,
    init: tuple[float, ...],
    rates: tuple[float, ...],
    cfg: GaitExperiment,
) -> tuple[Any, dict[str, float], str]:
    """Controller for one joint, its initial gains and the law's gain layout."""
    ku, tu = _ultimate(model)
    dt = cfg.dt
    if family == "amiri2023":
        zn = zn_pd_gains(ku, tu)
        start = {
            "mrac": (0.0, 0.0),
            "imrac-zn": (zn["K"], zn["Lambda"]),
            "imrac": init,
        }
        if name in start:
            ref = _user_model(cfg, model) or reference_model_2023(model, dt=dt)
            g0 = start[name]
            ctrl = MITPD2023(ref, np.array(g0), np.array(rates), dt=dt, options=cfg.options)
            return ctrl, {"K": float(g0[0]), "Lambda": float(g0[1])}, "pd"
        if name == "pd":
            return PD(init[0], init[1], dt=dt), {"K": init[0], "Lambda": init[1]}, "pd"
        pid = zn_pid_gains(ku, tu)
        return PID(pid["Kp"], pid["Ki"], pid["Kd"], dt=dt), pid, "pid"
    # 2019: the PID law; its Z-N gains are the IMRAC initialisation.
    if name in ("mrac", "imrac-zn", "imrac"):
        ref = _user_model(cfg, model) or reference_model_2019(model, *init, dt=dt)
        g0 = (0.0, 0.0, 0.0) if name == "mrac" else init
        ctrl19 = MITPID2019(
            ref, np.array(g0), np.array(rates), dt=dt, options=cfg.options, plant=model
        )
        return ctrl19, dict(zip(("Kp", "Ki", "Kd"), map(float, g0), strict=True)), "pid"
    if name == "pd":
        zn = zn_pd_gains(ku, tu)
        return PD(zn["K"], zn["Lambda"], dt=dt), zn, "pd"
    kp, ki, kd = (float(v) for v in init)
    return PID(kp, ki, kd, dt=dt), {"Kp": kp, "Ki": ki, "Kd": kd}, "pid"


def _user_model(cfg: GaitExperiment, model: JointModel) -> ReferenceModel | None:
    if cfg.reference_model is None:
        return None
    if cfg.reference_model == "2023":
        return reference_model_2023(model, dt=cfg.dt)
    if cfg.reference_model == "2019":
        ku, tu = _ultimate(model)
        g = zn_pid_gains(ku, tu)
        return reference_model_2019(model, g["Kp"], g["Ki"], g["Kd"], dt=cfg.dt)
    if isinstance(cfg.reference_model, str):  # validated in GaitExperiment
        raise ExperimentError(f"unknown reference model {cfg.reference_model!r}")
    num, den = cfg.reference_model
    return ReferenceModel(np.asarray(num, dtype=float), np.asarray(den, dtype=float), cfg.dt)


def _disturbance(cfg: GaitExperiment, n: int) -> FloatArray | None:
    if cfg.truth == "linear" or cfg.disturbance_nm == 0:
        return None
    rng = np.random.default_rng([cfg.seed, 1])
    t = np.arange(n) * cfg.dt
    w = 2 * np.pi / cfg.stride_s
    tau = np.zeros((n, 2))
    for j in range(2):
        for h in (1, 2, 3):
            phase = rng.uniform(0, 2 * np.pi)
            tau[:, j] += np.sin(h * w * t + phase) / h
        tau[:, j] *= cfg.disturbance_nm / max(1e-12, float(np.max(np.abs(tau[:, j]))))
    return tau


def joint_controllers(
    cfg: GaitExperiment, name: str
) -> tuple[list[Any], dict[str, dict[str, float]], list[str]]:
    """The controllers ``name`` uses on the hip and the knee under the settings ``cfg``.

    The same objects drive the simulated walk (:func:`run_gait_experiment`) and the real-time
    loop (:mod:`imrac.runtime`); their state is explicit, so one object serves both legs.

    Returns
    -------
    controllers : list
        ``[hip, knee]``, each with an explicit-state ``step`` at period ``cfg.dt``.
    initial_gains : dict
        ``{joint: {gain: value}}`` actually used.
    kinds : list of str
        ``"pd"`` or ``"pid"`` per joint (the gain layout).

    Examples
    --------
    >>> ctrls, gains, kinds = joint_controllers(GaitExperiment(), "imrac")
    >>> kinds, sorted(gains["hip"])
    (['pd', 'pd'], ['K', 'Lambda'])
    """
    if name not in CONTROLLERS:
        raise ExperimentError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    models = cfg.joint_models()
    inits = cfg.initial_gains or PAPER_INITIAL_GAINS[cfg.family]
    rates = cfg.rates or {j: DEFAULT_RATES[cfg.family] for j in JOINTS}
    for j in JOINTS:
        if j not in inits or j not in rates:
            raise ExperimentError(f"initial gains and rates are needed for the {j}")
    parts: list[Any] = []
    kinds: list[str] = []
    used: dict[str, dict[str, float]] = {}
    for j in JOINTS:
        try:
            c, g0, kind = _joint_controller(
                name, cfg.family, models[j], tuple(inits[j]), tuple(rates[j]), cfg
            )
        except AdaptiveError as exc:
            raise ExperimentError(f"{name}, {j}: {exc}") from None
        parts.append(c)
        kinds.append(kind)
        used[j] = g0
    return parts, used, kinds


def run_gait_experiment(cfg: GaitExperiment | None = None) -> GaitResult:
    """Run every requested controller on the same walk and summarise (2023 Table 6 layout).

    Examples
    --------
    >>> r = run_gait_experiment(GaitExperiment(truth="linear", duration_s=2.0,
    ...                                        controllers=("imrac",)))
    >>> sorted(r.stats["imrac"])
    ['hip', 'knee']
    """
    cfg = cfg or GaitExperiment()
    models = cfg.joint_models()
    ref = cfg.reference
    if ref is None:
        ref = gait_reference(
            stride_s=cfg.stride_s, amplitude=cfg.amplitude, duration_s=cfg.duration_s, dt=cfg.dt
        )
    elif abs(ref.dt - cfg.dt) > 1e-12:
        raise ExperimentError("the reference is sampled at a different period than the loop")
    n = ref.n_samples
    stepper: PlantStepper
    if cfg.truth == "linear":
        stepper = LinearJoints([models["hip"], models["knee"]], cfg.dt)
        sensor = SensorChain()
        actuator = ActuatorChain(pwm_bits=None)
        rng = None
    else:
        stepper = LegModel(virtual_leg(models["hip"], models["knee"])).discretize(cfg.dt)
        sensor = SensorChain(
            counts_per_rev=cfg.encoder_cpr or None,
            noise_std_rad=cfg.noise_std_rad,
            delay_samples=cfg.delay_samples,
        )
        actuator = ActuatorChain()
        rng = np.random.default_rng([cfg.seed, 0])
    torque = _disturbance(cfg, n)
    records: dict[str, LoopRecord] = {}
    stats: dict[str, dict[str, dict[str, Any]]] = {}
    frozen: dict[str, dict[str, FrozenGainAnalysis]] = {}
    used: dict[str, dict[str, dict[str, float]]] = {}
    diverged: list[str] = []
    for name in cfg.controllers:
        parts, used[name], kinds = joint_controllers(cfg, name)
        # Same seed for every controller: each one meets the same noise and disturbance.
        run_rng = None if rng is None else np.random.default_rng([cfg.seed, 0])
        with np.errstate(over="ignore", invalid="ignore"):
            rec = simulate_loop(
                stepper, PerJoint(parts), ref.angles_rad, actuator=actuator, sensor=sensor,
                torque=torque, rng=run_rng,
            )  # fmt: skip
        records[name] = rec
        tm = rec.tracking()
        stats[name] = {
            j: {
                "me": float(tm.me[0, i]),
                "ae": float(tm.ae[0, i]),
                "rms": float(tm.rms[0, i]),
                "stable": bool(tm.stable[0, i]),
            }
            for i, j in enumerate(JOINTS)
        }
        if not bool(np.all(tm.stable)):
            diverged.append(name)
        if name in ("mrac", "imrac-zn", "imrac"):
            frozen[name] = {}
            for i, j in enumerate(JOINTS):
                names = ("K", "Lambda") if kinds[i] == "pd" else ("Kp", "Ki", "Kd")
                gains = np.column_stack([rec.signals[g][:, 0, i] for g in names])
                frozen[name][j] = frozen_gain_analysis(
                    models[j], kinds[i], rec.time, gains, every_s=1.0
                )
    return GaitResult(cfg, ref, records, stats, diverged, frozen, used)


def parse_controllers(text: str) -> tuple[str, ...]:
    """``"mrac,imrac-zn,imrac"`` -> tuple, validated."""
    names = tuple(s.strip().lower() for s in text.split(",") if s.strip())
    for n in names:
        if n not in CONTROLLERS:
            raise ExperimentError(f"unknown controller {n!r}; known: {', '.join(CONTROLLERS)}")
    if not names:
        raise ExperimentError("no controller given")
    return names
