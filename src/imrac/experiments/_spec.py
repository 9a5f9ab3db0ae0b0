"""The controller specification: one frozen, validated description of a controller for both
joints, the artefact that ``imrac design`` writes and every front end consumes.

A :class:`ControllerSpec` names the law, per joint the initial gains, adaptation rates, the
reference model and the projection box, the options of the MIT rule, the derivative filter,
the voltage limit and the control rate, plus its provenance (how it was obtained, for which
joint models).  It is validated once, here; everything else trusts it.  :meth:`to_json` /
:meth:`from_json` give the versioned, human-readable file (JSON); this module does no I/O.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..adaptive._mit import MITPD2023, MITPID2019, AdaptiveOptions
from ..adaptive._reference import AdaptiveError, ReferenceModel
from ..control._pid import PD, PID, ControllerError
from ..defaults import MAX_SUPPLY_V, SUPPLY_V
from ..errors import InputError
from ..plants._joint import JointModel

__all__ = ["LAWS", "SPEC_VERSION", "ControllerSpec", "JointSpec", "SpecError", "models_digest"]

SPEC_FORMAT = "imrac-controller"
SPEC_VERSION = 1
JOINTS: tuple[str, str] = ("hip", "knee")
# law -> (gain names, adaptive?)
LAWS: Mapping[str, tuple[tuple[str, ...], bool]] = {
    "mit-pd-2023": (("K", "Lambda"), True),
    "mit-pid-2019": (("Kp", "Ki", "Kd"), True),
    "pd": (("K", "Lambda"), False),
    "pid": (("Kp", "Ki", "Kd"), False),
}
OPTION_KEYS: tuple[str, ...] = ("normalised", "nu", "leakage", "dead_zone", "freeze_on_saturation")
# Physical sanity limits of a specification (not tuning bounds): a gain of 1e6 V/rad or a
# 100 kHz loop is not a controller for a DC-motor joint, it is a typing error.
MAX_GAIN = 1e6
MAX_RATE_HZ = 20_000.0
MIN_RATE_HZ = 50.0
MAX_V = MAX_SUPPLY_V


class SpecError(InputError):
    """A controller specification (or its file) that cannot be used: one clear line."""


def _finite(name: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SpecError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or not (lo <= v <= hi):
        raise SpecError(f"{name} must be a finite number in [{lo:g}, {hi:g}], got {value!r}")
    return v


def _coefs(name: str, seq: Any) -> tuple[float, ...]:
    if not isinstance(seq, list | tuple) or not seq:
        raise SpecError(f"{name} must be a non-empty list of numbers")
    return tuple(_finite(f"{name}[{i}]", v) for i, v in enumerate(seq))


def models_digest(models: Mapping[str, JointModel]) -> str:
    """SHA-256 (first 16 hex digits) of the hip and knee coefficients, rounded to 12
    significant digits so a JSON round trip gives the same digest."""
    text = ";".join(
        f"{j}:" + ",".join(f"{c:.12g}" for c in _model_coefs(models[j])) for j in JOINTS
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _model_coefs(m: JointModel) -> tuple[float, float, float, float, float]:
    return (float(m.b), float(m.a1), float(m.a2), float(m.a3), float(m.a4))


@dataclass(frozen=True)
class JointSpec:
    """One joint of a :class:`ControllerSpec`.

    Parameters
    ----------
    gains : mapping
        Initial (or fixed) gains by name, in the law's order (``K, Lambda`` or ``Kp, Ki, Kd``).
    rates : mapping
        Adaptation rates by the same names (adaptive laws; empty for fixed laws).
    reference_num, reference_den : tuple of float
        Continuous reference model ``num/den`` of the adaptive laws (empty for fixed laws).
    lower, upper : mapping, optional
        Projection box of the adapted gains (robust MIT rule); absent = no projection.
    """

    gains: Mapping[str, float]
    rates: Mapping[str, float] = field(default_factory=dict)
    reference_num: tuple[float, ...] = ()
    reference_den: tuple[float, ...] = ()
    lower: Mapping[str, float] | None = None
    upper: Mapping[str, float] | None = None

    def vector(self, names: tuple[str, ...], what: str = "gains") -> np.ndarray:
        """Values of ``what`` in the order ``names``."""
        src = getattr(self, what)
        return np.array([float(src[n]) for n in names])


@dataclass(frozen=True)
class ControllerSpec:
    """Both joints' controller, validated at construction (:class:`SpecError`).

    Parameters
    ----------
    law : {"mit-pd-2023", "mit-pid-2019", "pd", "pid"}
        The 2023 MIT-rule PD (eqs 13-25), the 2019 MIT-rule PID (eqs 33-48), or the same
        structure with fixed gains.
    rate_hz : float
        Control rate.
    joints : mapping
        ``{"hip": JointSpec, "knee": JointSpec}``.
    models : mapping
        ``{"hip": (b, a1, a2, a3, a4), "knee": ...}``: the joint models it was made for.
    options : mapping
        MIT-rule options (:data:`OPTION_KEYS`; adaptive laws).
    derivative_filter_s : float
        Time constant of the derivative filter.
    v_max : float
        Voltage limit (supply) of the controller's anti-windup and the actuator.
    name : str
        What it is called in reports (``imrac``, ``imrac-zn``...).
    provenance : mapping
        How it was obtained: method, objective and its settings, seed, figures, version, date
        (JSON values; not interpreted).
    """

    law: str
    rate_hz: float
    joints: Mapping[str, JointSpec]
    models: Mapping[str, tuple[float, ...]]
    options: Mapping[str, Any] = field(default_factory=dict)
    derivative_filter_s: float = 2e-3
    v_max: float = SUPPLY_V
    name: str = ""
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise SpecError(f"law must be one of {', '.join(LAWS)}, got {self.law!r}")
        names, adaptive = LAWS[self.law]
        _finite("rate_hz", self.rate_hz, lo=MIN_RATE_HZ, hi=MAX_RATE_HZ)
        _finite("derivative_filter_s", self.derivative_filter_s, lo=0.0, hi=1.0)
        _finite("v_max", self.v_max, lo=1e-3, hi=MAX_V)
        if set(self.joints) != set(JOINTS) or set(self.models) != set(JOINTS):
            raise SpecError("joints and models need exactly 'hip' and 'knee'")
        models = {}
        for j in JOINTS:
            c = _coefs(f"models.{j}", list(self.models[j]))
            if len(c) != 5 or min(c) <= 0:
                raise SpecError(f"models.{j} must be 5 positive coefficients b, a1..a4")
            models[j] = c
        object.__setattr__(self, "models", models)
        joints = {}
        for j in JOINTS:
            js = self.joints[j]
            if not isinstance(js, JointSpec):
                raise SpecError(f"joints.{j} must be a JointSpec")
            joints[j] = self._check_joint(j, js, names, adaptive)
        object.__setattr__(self, "joints", joints)
        opts = dict(self.options)
        unknown = set(opts) - set(OPTION_KEYS)
        if unknown:
            raise SpecError(f"unknown option(s) {', '.join(sorted(unknown))}")
        if adaptive:
            try:
                self.adaptive_options("hip")
            except AdaptiveError as exc:
                raise SpecError(f"options: {exc}") from None
        elif opts:
            raise SpecError(f"a fixed {self.law} law takes no adaptation options")
        object.__setattr__(self, "options", opts)
        try:
            json.dumps(dict(self.provenance), allow_nan=False)
        except (TypeError, ValueError):
            raise SpecError("provenance must hold JSON values only (finite numbers)") from None
        # Build once: a spec that cannot make its controllers is not a spec.
        try:
            self.controllers()
        except (AdaptiveError, ControllerError) as exc:
            raise SpecError(str(exc)) from None

    def _check_joint(
        self, j: str, js: JointSpec, names: tuple[str, ...], adaptive: bool
    ) -> JointSpec:
        def named(what: str, src: Mapping[str, float] | None, lo: float) -> dict[str, float]:
            if src is None:
                return {}
            if set(src) != set(names):
                raise SpecError(
                    f"joints.{j}.{what} must name exactly {', '.join(names)}, got "
                    f"{', '.join(src) or 'nothing'}"
                )
            return {n: _finite(f"joints.{j}.{what}.{n}", src[n], lo=lo, hi=MAX_GAIN) for n in names}

        gains = named("gains", js.gains, -MAX_GAIN)
        if adaptive:
            rates = named("rates", js.rates, 0.0)
            num = _coefs(f"joints.{j}.reference_num", list(js.reference_num))
            den = _coefs(f"joints.{j}.reference_den", list(js.reference_den))
            lower = named("lower", js.lower, -MAX_GAIN) if js.lower is not None else None
            upper = named("upper", js.upper, -MAX_GAIN) if js.upper is not None else None
            if lower and upper and any(lower[n] > upper[n] for n in names):
                raise SpecError(f"joints.{j}: projection lower bound above upper")
        else:
            if js.rates or js.reference_num or js.reference_den or js.lower or js.upper:
                raise SpecError(f"joints.{j}: a fixed {self.law} law takes no rates, model or box")
            rates, num, den, lower, upper = {}, (), (), None, None
        return JointSpec(gains, rates, num, den, lower, upper)

    # ------------------------------------------------------------------ derived

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Gain names of the law, in order."""
        return LAWS[self.law][0]

    @property
    def adaptive(self) -> bool:
        """True for the MIT-rule laws."""
        return LAWS[self.law][1]

    @property
    def kind(self) -> str:
        """``"pd"`` or ``"pid"``: the gain layout."""
        return "pd" if self.gain_names == ("K", "Lambda") else "pid"

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / float(self.rate_hz)

    def joint_models(self) -> dict[str, JointModel]:
        """The models the spec was made for."""
        out = {}
        for j in JOINTS:
            b, a1, a2, a3, a4 = self.models[j]
            out[j] = JointModel(b, a1, a2, a3, a4, name=f"{self.name or 'spec'}:{j}")
        return out

    @property
    def digest(self) -> str:
        """:func:`models_digest` of :attr:`models`."""
        return models_digest(self.joint_models())

    def adaptive_options(self, joint: str) -> AdaptiveOptions:
        """The MIT rule's options with the joint's projection box."""
        js = self.joints[joint]
        names = self.gain_names
        kw: dict[str, Any] = {k: self.options[k] for k in OPTION_KEYS if k in self.options}
        for k in ("normalised", "freeze_on_saturation"):
            if k in kw and not isinstance(kw[k], bool):
                raise SpecError(f"options.{k} must be true or false")
        for k in ("nu", "leakage", "dead_zone"):
            if k in kw:
                kw[k] = _finite(f"options.{k}", kw[k], lo=0.0)
        if js.lower:
            kw["lower"] = np.array([js.lower[n] for n in names])
        if js.upper:
            kw["upper"] = np.array([js.upper[n] for n in names])
        return AdaptiveOptions(**kw)

    def controllers(self) -> list[Any]:
        """``[hip, knee]`` controllers with an explicit-state ``step`` at :attr:`dt`."""
        out: list[Any] = []
        dt = self.dt
        models = self.joint_models()
        for j in JOINTS:
            js = self.joints[j]
            g = js.vector(self.gain_names)
            common = {
                "dt": dt,
                "derivative_filter_s": self.derivative_filter_s,
                "u_max": self.v_max,
            }
            if self.law == "pd":
                out.append(PD(g[0], g[1], **common))
            elif self.law == "pid":
                out.append(PID(g[0], g[1], g[2], **common))
            else:
                ref = ReferenceModel(
                    np.array(js.reference_num), np.array(js.reference_den), dt, label=self.law
                )
                rates = js.vector(self.gain_names, "rates")
                opts = self.adaptive_options(j)
                if self.law == "mit-pd-2023":
                    out.append(MITPD2023(ref, g, rates, options=opts, **common))
                else:
                    out.append(MITPID2019(ref, g, rates, options=opts, plant=models[j], **common))
        return out

    def initial_gains(self) -> dict[str, dict[str, float]]:
        """``{joint: {gain: value}}``."""
        return {j: dict(self.joints[j].gains) for j in JOINTS}

    def check_models(self, models: Mapping[str, JointModel]) -> None:
        """Refuse use on other joint models than the spec was made for."""
        got = models_digest(models)
        if got != self.digest:
            raise SpecError(
                f"controller {self.name or 'file'} was made for models {self.digest}, "
                f"the models in use are {got}: design it for these models (imrac design)"
            )

    # ------------------------------------------------------------------ file form

    def to_dict(self) -> dict[str, Any]:
        """The file's content (JSON-ready)."""
        joints: dict[str, Any] = {}
        for j in JOINTS:
            js = self.joints[j]
            d: dict[str, Any] = {"gains": dict(js.gains)}
            if self.adaptive:
                d["rates"] = dict(js.rates)
                d["reference_model"] = {
                    "num": list(js.reference_num),
                    "den": list(js.reference_den),
                }
                if js.lower is not None:
                    d["lower"] = dict(js.lower)
                if js.upper is not None:
                    d["upper"] = dict(js.upper)
            joints[j] = d
        return {
            "format": SPEC_FORMAT,
            "version": SPEC_VERSION,
            "name": self.name,
            "law": self.law,
            "rate_hz": float(self.rate_hz),
            "derivative_filter_s": float(self.derivative_filter_s),
            "v_max": float(self.v_max),
            "options": dict(self.options),
            "joints": joints,
            "models": {j: list(self.models[j]) for j in JOINTS},
            "models_digest": self.digest,
            "provenance": dict(self.provenance),
        }

    def to_json(self) -> str:
        """Human-readable JSON (the sections in :meth:`to_dict` order, two-space indent)."""
        return json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"

    @classmethod
    def from_dict(cls, d: Any) -> ControllerSpec:
        """Inverse of :meth:`to_dict`; unknown keys, a foreign format, another version or a
        digest that does not match the stored models are refused (:class:`SpecError`)."""
        if not isinstance(d, dict):
            raise SpecError("a controller file holds one JSON object")
        if d.get("format") != SPEC_FORMAT:
            raise SpecError(f"not an imrac controller file (format {d.get('format')!r})")
        if d.get("version") != SPEC_VERSION:
            raise SpecError(
                f"controller file version {d.get('version')!r}; this imrac reads version "
                f"{SPEC_VERSION}"
            )
        top = {"format", "version", "name", "law", "rate_hz", "derivative_filter_s", "v_max",
               "options", "joints", "models", "models_digest", "provenance"}  # fmt: skip
        _no_unknown("controller file", d, top)
        for k in ("law", "rate_hz", "joints", "models", "models_digest"):
            if k not in d:
                raise SpecError(f"controller file: {k} is missing")
        joints_raw = d["joints"]
        if not isinstance(joints_raw, dict):
            raise SpecError("controller file: joints must be an object")
        joints = {}
        for j, jd in joints_raw.items():
            if not isinstance(jd, dict):
                raise SpecError(f"joints.{j} must be an object")
            _no_unknown(f"joints.{j}", jd, {"gains", "rates", "reference_model", "lower", "upper"})
            rm = jd.get("reference_model", {"num": [], "den": []})
            if not isinstance(rm, dict):
                raise SpecError(f"joints.{j}.reference_model must be an object")
            _no_unknown(f"joints.{j}.reference_model", rm, {"num", "den"})
            for key in ("gains", "rates", "lower", "upper"):
                if key in jd and not isinstance(jd[key], dict):
                    raise SpecError(f"joints.{j}.{key} must be an object")
            if "gains" not in jd:
                raise SpecError(f"joints.{j}.gains is missing")
            num, den = rm.get("num", []), rm.get("den", [])
            if not isinstance(num, list) or not isinstance(den, list):
                raise SpecError(f"joints.{j}.reference_model num/den must be lists")
            joints[j] = JointSpec(
                jd["gains"], jd.get("rates", {}), tuple(num), tuple(den), jd.get("lower"),
                jd.get("upper"),
            )  # fmt: skip
        models = d["models"]
        if not isinstance(models, dict):
            raise SpecError("controller file: models must be an object")
        for key in ("options", "provenance"):
            if key in d and not isinstance(d[key], dict):
                raise SpecError(f"controller file: {key} must be an object")
        spec = cls(
            law=d["law"] if isinstance(d["law"], str) else repr(d["law"]),
            rate_hz=d["rate_hz"],
            joints=joints,
            models={j: tuple(v) if isinstance(v, list) else v for j, v in models.items()},
            options=d.get("options", {}),
            derivative_filter_s=d.get("derivative_filter_s", 2e-3),
            v_max=d.get("v_max", SUPPLY_V),
            name=str(d.get("name", "")),
            provenance=d.get("provenance", {}),
        )
        if d["models_digest"] != spec.digest:
            raise SpecError(
                f"controller file: models_digest {d['models_digest']!r} does not match its "
                f"models ({spec.digest}): the file was edited or is corrupt"
            )
        return spec

    @classmethod
    def from_json(cls, text: str) -> ControllerSpec:
        """Parse the file's text."""
        try:
            d = json.loads(text, parse_constant=_reject_constant)
        except RecursionError:
            raise SpecError("controller file is nested too deeply") from None
        except ValueError as exc:
            msg = str(exc).splitlines()[0][:200]
            raise SpecError(f"controller file is not valid JSON: {msg}") from None
        return cls.from_dict(d)

    def replace(self, **changes: Any) -> ControllerSpec:
        """A copy with fields changed (validated again)."""
        kw: dict[str, Any] = {
            "law": self.law, "rate_hz": self.rate_hz, "joints": self.joints,
            "models": self.models, "options": self.options,
            "derivative_filter_s": self.derivative_filter_s, "v_max": self.v_max,
            "name": self.name, "provenance": self.provenance,
        }  # fmt: skip
        kw.update(changes)
        return ControllerSpec(**kw)


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a controller file may hold")


def _no_unknown(where: str, d: Mapping[str, Any], known: set[str]) -> None:
    unknown = sorted(set(d) - known)
    if unknown:
        shown = ", ".join(repr(k)[:40] for k in unknown[:5])
        raise SpecError(f"{where}: unknown key(s) {shown}")
