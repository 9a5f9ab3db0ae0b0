"""The papers' walking experiments on the virtual exoskeleton (or the identified models alone).

One leg (the papers' exoskeleton is symmetric; the 2023 paper controls one leg), hip and knee,
tracking a walking reference, for each requested controller:

``mrac``         adaptive, gains from zero;
``imrac-zn``     adaptive, gains initialised by Ziegler-Nichols;
``imrac``        adaptive, initialised *for the loop that runs*: gains, reference model and
                 adaptation rates from :func:`~imrac.experiments.design_controller` for the
                 models in use (``GaitExperiment.design``, or designed on the fly and
                 memoised);
``imrac-paper``  adaptive, initialised with the papers' printed gains (2023: PSO hip, GA
                 knee; 2019: Table 2) — what ``imrac reproduce`` compares with the papers;
``pd``           the designed gains of ``imrac`` held fixed;
``pid``          fixed Z-N PID.

Every name is a :class:`~imrac.experiments.ControllerSpec` (:func:`controller_spec`); the
loops are built from specs only.  For ``mrac``, ``imrac-zn`` and ``imrac-paper`` the
adaptive law follows the plant family: ``amiri2023`` uses the 2023 PD law (eqs 13-25) with
the ``H0 G`` reference model (eq 19); ``amiri2019`` the 2019 MIT-rule PID (eqs 33-48) with
the closed-loop reference model (eq 34).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._choices import ADAPTIVE, CONTROLLERS
from ..adaptive._analysis import FrozenGainAnalysis, frozen_gain_analysis
from ..adaptive._mit import AdaptiveOptions, check_rates
from ..adaptive._reference import (
    AdaptiveError,
    ReferenceModel,
    reference_model_2019,
    reference_model_2023,
)
from ..control._joints import PerJoint
from ..defaults import MAX_AMPLITUDE, MIN_DESIGN_AMPLITUDE, SUPPLY_V
from ..errors import InputError
from ..metrics._json import json_value
from ..papers import TABLE2_2019, TABLE3_2023, TABLE4_2023
from ..plants._chain import ActuatorChain, SensorChain
from ..plants._joint import JointModel, preset_family
from ..plants._leg import LegModel, virtual_leg
from ..sim._sampled import LinearJoints, LoopRecord, PlantStepper, simulate_loop
from ..stability._margins import ultimate_gain
from ..trajectories import Trajectory, gait_reference
from ..tuning._zn import zn_pd_gains, zn_pid_gains
from ._design import DesignSettings, design_controller, fixed_gains, interaction_torque
from ._spec import ControllerSpec, JointSpec, SpecError

FloatArray = NDArray[np.float64]
Truth = Literal["linear", "nonlinear"]
JOINTS: tuple[str, str] = ("hip", "knee")
V_MAX = SUPPLY_V  # the actuator chain's saturation (imrac.defaults)

__all__ = [
    "ADAPTIVE",
    "CONTROLLERS",
    "DEFAULT_RATES",
    "JOINTS",
    "PAPER_INITIAL_GAINS",
    "ExperimentError",
    "GaitExperiment",
    "GaitResult",
    "Truth",
    "controller_spec",
    "design_settings",
    "designed_spec",
    "joint_controllers",
    "parse_controllers",
    "robust_options",
    "run_gait_experiment",
]

# Printed initial gains (:mod:`imrac.papers`).  2023: IMRAC takes the hip from PSO (Table 4)
# and the knee from GA (Table 3), the choice the paper makes after Table 5.  2019: Z-N (Table 2).
PAPER_INITIAL_GAINS: dict[str, dict[str, tuple[float, ...]]] = {
    "amiri2023": {
        "hip": tuple(TABLE4_2023["hip"].values()),
        "knee": tuple(TABLE3_2023["knee"].values()),
    },
    "amiri2019": {
        "hip": tuple(TABLE2_2019["hip"].values()),
        "knee": tuple(TABLE2_2019["knee"].values()),
    },
}
# The papers print no adaptation gains; these let MRAC's gains rise visibly within a 78 s walk
# without destabilising the identified models.
DEFAULT_RATES: dict[str, tuple[float, ...]] = {
    "amiri2023": (1.0, 1.0),
    "amiri2019": (50.0, 50.0, 5.0),
}


class ExperimentError(InputError):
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
        ``{"hip": (...), "knee": (...)}`` for ``imrac-paper`` (default: the papers' printed
        gains).
    rates : dict, optional
        Adaptation gains per joint of ``mrac``, ``imrac-zn`` and ``imrac-paper`` (default
        :data:`DEFAULT_RATES`; must be >= 0).  ``imrac`` carries its designed rates.
    design : ControllerSpec, optional
        The designed IMRAC (``imrac design``, a controller file) for ``imrac`` and ``pd``;
        default: designed on the fly for these models and settings (memoised).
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
    design: ControllerSpec | None = None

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
        if self.design is not None:
            if not isinstance(self.design, ControllerSpec):
                raise ExperimentError("design must be a ControllerSpec")
            if abs(self.design.dt - self.dt) > 1e-12:
                raise ExperimentError(
                    f"the controller was designed for {self.design.rate_hz:g} Hz, the loop "
                    f"runs at {1 / self.dt:g} Hz"
                )
            try:
                self.design.check_models(self.joint_models())
            except SpecError as exc:
                raise ExperimentError(str(exc)) from None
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
            try:
                check_rates(r, n_gains, f"{joint} adaptation gains")
            except AdaptiveError as exc:
                raise ExperimentError(str(exc)) from None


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

    def plot(self) -> Any:
        """Angles and tracking errors, hip and knee (:func:`imrac.plotting.gait_tracking_figure`;
        matplotlib is imported only when called)."""
        from ..plotting import gait_tracking_figure

        return gait_tracking_figure(self)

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


def _paper_style(name: str, cfg: GaitExperiment, j: str, model: JointModel) -> JointSpec:
    """One joint of ``mrac``, ``imrac-zn`` or ``imrac-paper`` (the papers' construction)."""
    ku, tu = _ultimate(model)
    dt = cfg.dt
    rates = tuple((cfg.rates or {}).get(j, DEFAULT_RATES[cfg.family]))
    if cfg.family == "amiri2023":
        names: tuple[str, ...] = ("K", "Lambda")
        zn = zn_pd_gains(ku, tu)
        inits = cfg.initial_gains or PAPER_INITIAL_GAINS[cfg.family]
        start = {"mrac": (0.0, 0.0), "imrac-zn": (zn["K"], zn["Lambda"]),
                 "imrac-paper": tuple(inits[j])}  # fmt: skip
        g0 = start[name]
        ref = _user_model(cfg, model) or reference_model_2023(model, dt=dt)
    else:
        names = ("Kp", "Ki", "Kd")
        inits = cfg.initial_gains or PAPER_INITIAL_GAINS[cfg.family]
        init = tuple(inits[j])
        ref = _user_model(cfg, model) or reference_model_2019(model, *init, dt=dt)
        # 2019: the printed gains are the Z-N ones (Table 2), so IMRAC-ZN starts from them.
        g0 = (0.0, 0.0, 0.0) if name == "mrac" else init
    if len(g0) != len(names):
        raise ExperimentError(f"{j}: {len(names)} initial gains expected, got {len(g0)}")
    lower, upper = cfg.options.lower, cfg.options.upper

    def box(v: Any) -> dict[str, float] | None:
        if v is None:
            return None
        arr = np.broadcast_to(np.asarray(v, dtype=float), (len(names),))
        return dict(zip(names, map(float, arr), strict=True))

    return JointSpec(
        gains=dict(zip(names, map(float, g0), strict=True)),
        rates=dict(zip(names, map(float, rates), strict=True)),
        reference_num=tuple(map(float, ref.filter.num)),
        reference_den=tuple(map(float, ref.filter.den)),
        lower=box(lower), upper=box(upper),
    )  # fmt: skip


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


_DESIGNS: dict[tuple[Any, ...], ControllerSpec] = {}


def robust_options(family: str) -> AdaptiveOptions:
    """The robust MIT rule (:meth:`AdaptiveOptions.robust`) with the family's default gain box
    as projection: what ``imrac run`` and the clinic use by default and ``--robust`` selects
    in ``experiment gait`` and ``campaign`` (the one place these options are assembled)."""
    from ..tuning._objective import default_bounds

    box = default_bounds("pd" if family == "amiri2023" else "pid")
    return AdaptiveOptions.robust(box.lower, box.upper)


def design_settings(cfg: GaitExperiment) -> DesignSettings:
    """The design settings ``imrac`` uses for an experiment's loop (its rate, walk and
    sensor chain)."""
    return DesignSettings(
        law="pd" if cfg.family == "amiri2023" else "pid", rate_hz=1.0 / cfg.dt,
        stride_s=cfg.stride_s,
        amplitude=max(MIN_DESIGN_AMPLITUDE, min(cfg.amplitude, MAX_AMPLITUDE)),
        encoder_cpr=cfg.encoder_cpr, noise_std_rad=cfg.noise_std_rad,
        delay_samples=cfg.delay_samples, disturbance_nm=cfg.disturbance_nm,
    )  # fmt: skip


def designed_spec(cfg: GaitExperiment) -> ControllerSpec:
    """``cfg.design``, or the design for ``cfg``'s models and loop, computed once per process
    and key (models, :func:`design_settings`)."""
    if cfg.design is not None:
        return cfg.design
    from .. import __version__

    models = cfg.joint_models()
    settings = design_settings(cfg)
    key = (tuple((m.b, m.a1, m.a2, m.a3, m.a4) for m in (models["hip"], models["knee"])),
           repr(settings))  # fmt: skip
    if key not in _DESIGNS:
        _DESIGNS[key] = design_controller(models, settings, version=__version__).spec
    return _DESIGNS[key]


def controller_spec(cfg: GaitExperiment, name: str) -> ControllerSpec:
    """The :class:`ControllerSpec` that controller ``name`` means under ``cfg``.

    Examples
    --------
    >>> controller_spec(GaitExperiment(), "imrac-paper").joints["hip"].gains
    {'K': 5.3422, 'Lambda': 19.9215}
    """
    if name not in CONTROLLERS:
        raise ExperimentError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    models = cfg.joint_models()
    coefs = {j: (m.b, m.a1, m.a2, m.a3, m.a4) for j, m in models.items()}
    rate = 1.0 / cfg.dt
    try:
        if name == "imrac":
            return designed_spec(cfg).replace(name="imrac")
        if name == "pd":
            return fixed_gains(designed_spec(cfg), "pd")
        if name == "pid":
            joints = {}
            for j in JOINTS:
                ku, tu = _ultimate(models[j])
                joints[j] = JointSpec(zn_pid_gains(ku, tu))
            return ControllerSpec("pid", rate, joints, coefs, name="pid",
                                  provenance={"method": "Ziegler-Nichols (2019)"})  # fmt: skip
        law = "mit-pd-2023" if cfg.family == "amiri2023" else "mit-pid-2019"
        joints = {j: _paper_style(name, cfg, j, models[j]) for j in JOINTS}
        o = cfg.options
        opts = {
            "normalised": o.normalised,
            "nu": o.nu,
            "leakage": o.leakage,
            "dead_zone": o.dead_zone,
            "freeze_on_saturation": o.freeze_on_saturation,
        }
        source = {"mrac": "zero", "imrac-zn": "Ziegler-Nichols",
                  "imrac-paper": "the papers' printed gains"}[name]  # fmt: skip
        return ControllerSpec(law, rate, joints, coefs, options=opts, name=name,
                              provenance={"method": f"initial gains: {source}"})  # fmt: skip
    except (SpecError, AdaptiveError) as exc:
        raise ExperimentError(f"{name}: {exc}") from None


def _disturbance(cfg: GaitExperiment, n: int) -> FloatArray | None:
    if cfg.truth == "linear" or cfg.disturbance_nm == 0:
        return None
    return interaction_torque(n, cfg.dt, cfg.stride_s, cfg.disturbance_nm, cfg.seed)


def joint_controllers(
    cfg: GaitExperiment, name: str
) -> tuple[list[Any], dict[str, dict[str, float]], list[str]]:
    """The controllers ``name`` uses on the hip and the knee under the settings ``cfg``
    (built from :func:`controller_spec`).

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
    >>> ctrls, gains, kinds = joint_controllers(GaitExperiment(), "imrac-zn")
    >>> kinds, sorted(gains["hip"])
    (['pd', 'pd'], ['K', 'Lambda'])
    """
    spec = controller_spec(cfg, name)
    try:
        return spec.controllers(), spec.initial_gains(), [spec.kind, spec.kind]
    except SpecError as exc:
        raise ExperimentError(f"{name}: {exc}") from None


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
        if name in ADAPTIVE:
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
