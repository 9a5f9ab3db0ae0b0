"""Reference models of the adaptive loops and the discrete LTI filters they run on."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ..errors import InputError
from ..plants._batch import as_plant_batch
from ..sim._lti import poly_add, poly_mul, tf_realisation, zoh
from ..stability._poles import poles

FloatArray = NDArray[np.float64]

__all__ = [
    "AdaptiveError",
    "DiscreteFilter",
    "FilterState",
    "ReferenceModel",
    "as_reference_model",
    "reference_model_2019",
    "reference_model_2023",
]


class AdaptiveError(InputError):
    """Adaptive-controller settings that cannot be used."""


class FilterState(NamedTuple):
    """State of a :class:`DiscreteFilter`, shape (*signal_shape, n)."""

    x: FloatArray


@dataclass(frozen=True)
class DiscreteFilter:
    """Strictly proper SISO ``num/den`` held as an exact ZOH realisation at period ``dt``.

    The state is the controllable canonical one, ``x = [z, z', ..., z^(n-1)]`` with
    ``den(s) z = u``, so the derivatives of ``z`` (which the MIT-rule sensitivities need) are
    states, and the output is ``C x`` (evaluated *before* the input of the same sample acts,
    as a sampled sensor would see it).

    Parameters
    ----------
    num, den : array_like
        Continuous-time coefficients, highest power first (``deg num < deg den``).
    dt : float
        Sample period in s.
    """

    num: FloatArray
    den: FloatArray
    dt: float
    _Ad: FloatArray = field(init=False, repr=False, compare=False)
    _Bd: FloatArray = field(init=False, repr=False, compare=False)
    _C: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        num = np.trim_zeros(np.atleast_1d(np.asarray(self.num, dtype=float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(self.den, dtype=float)), "f")
        if den.size < 2 or num.size >= den.size:
            raise AdaptiveError("a reference model or filter must be strictly proper")
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise AdaptiveError("reference model coefficients must be finite")
        check_period(self.dt, AdaptiveError, "filter period dt")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        A, B, C = tf_realisation(num[None, :], den[None, :])
        Ad, Bd = zoh(A, B, self.dt)
        object.__setattr__(self, "_Ad", Ad[0])
        object.__setattr__(self, "_Bd", Bd[0])
        object.__setattr__(self, "_C", C[0])

    @property
    def order(self) -> int:
        """Number of states."""
        return int(self.den.size - 1)

    @property
    def matrices(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(Ad, Bd, C)`` of the exact ZOH realisation."""
        return self._Ad, self._Bd, self._C

    def poles(self) -> NDArray[np.complex128]:
        """Continuous poles (rad/s)."""
        return poles(self.den)

    def is_stable(self) -> bool:
        """All continuous poles in the open left half plane."""
        return bool(np.all(self.poles().real < 0.0))

    def initial_state(self, shape: tuple[int, ...]) -> FilterState:
        """At rest."""
        return FilterState(np.zeros((*shape, self.order)))

    def output(self, state: FilterState) -> FloatArray:
        """``C x``."""
        return np.asarray(state.x @ self.matrices[2])

    def advance(self, state: FilterState, u: FloatArray) -> FilterState:
        """``x+ = Ad x + Bd u`` (input held over the period)."""
        Ad, Bd, _ = self.matrices
        return FilterState(state.x @ Ad.T + np.asarray(u)[..., None] * Bd)


@dataclass(frozen=True)
class ReferenceModel:
    """The ideal behaviour the adaptive loop is driven towards: ``theta_m = Gm(s) theta_d``.

    Parameters
    ----------
    num, den : array_like
        ``Gm`` coefficients (strictly proper, stable; refused otherwise).
    dt : float
        Control period in s.
    label : str
        Where the model comes from, for reports.
    """

    num: FloatArray
    den: FloatArray
    dt: float = 1e-3
    label: str = "user"
    _filter: DiscreteFilter = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        filt = DiscreteFilter(np.asarray(self.num), np.asarray(self.den), self.dt)
        if not filt.is_stable():
            worst = float(np.max(filt.poles().real))
            raise AdaptiveError(
                f"reference model is not stable (a pole has real part {worst:.4g} >= 0)"
            )
        object.__setattr__(self, "num", filt.num)
        object.__setattr__(self, "den", filt.den)
        object.__setattr__(self, "_filter", filt)

    @property
    def filter(self) -> DiscreteFilter:
        """The discrete realisation."""
        return self._filter

    @property
    def monic_den(self) -> FloatArray:
        """Denominator divided by its leading coefficient."""
        return np.asarray(self.den / self.den[0])

    @property
    def dc_gain(self) -> float:
        """``Gm(0)``."""
        return float(self.num[-1] / self.den[-1])


def _single_plant(plant: object) -> tuple[float, FloatArray]:
    batch = as_plant_batch(plant)
    if batch.size != 1:
        raise AdaptiveError("a reference model is built from one joint model")
    return float(batch.b[0]), batch.den[0]


def reference_model_2019(
    plant: object, kp: float, ki: float, kd: float, *, dt: float = 1e-3
) -> ReferenceModel:
    """2019 eq 34 / eqs 40-41: the PID closed loop of the plant with the nominal gains.

    ``Gm = b (Kd s^2 + Kp s + Ki) / (s a(s) + b (Kd s^2 + Kp s + Ki))`` — the same order as
    the closed loop (fourth).  Eq 42 prints ``a_m4 = b Kp s + b Ki``; the constant
    coefficient is ``b Ki`` (the ``b Kp s`` term is already ``a_m3 s``).  The printed eq 34
    numerator ``s^2 + b_m1 s + b_m2`` is the monic form of ``b (Kd s^2 + Kp s + Ki)``.

    Examples
    --------
    >>> m = reference_model_2019("amiri2019:hip", 5.2522, 9.9557, 0.3898)
    >>> round(m.dc_gain, 12)
    1.0
    """
    b, a = _single_plant(plant)
    gains = [float(kd), float(kp), float(ki)]
    if not all(np.isfinite(gains)):
        raise AdaptiveError("reference-model gains must be finite")
    num = b * np.array(gains)
    den = poly_add(poly_mul(a[None, :], np.array([[1.0, 0.0]])), num[None, :])[0]
    return ReferenceModel(num, den, dt, label=f"2019 eq 34: PID(Kp={kp:g}, Ki={ki:g}, Kd={kd:g})")


def reference_model_2023(
    plant: object, h0: float | None = None, *, dt: float = 1e-3
) -> ReferenceModel:
    """2023 eq 19: ``theta_m / theta_d = H0 G(s)``, the joint model itself scaled by ``H0``.

    The paper gives no value for ``H0``; the default ``H0 = a4 / b`` gives the model unit
    static gain, so ``theta_m`` follows a slow ``theta_d`` at the same amplitude.

    Examples
    --------
    >>> round(reference_model_2023("amiri2023:hip").dc_gain, 12)
    1.0
    """
    b, a = _single_plant(plant)
    h = a[-1] / b if h0 is None else float(h0)
    if not (np.isfinite(h) and h > 0):
        raise AdaptiveError(f"H0 must be a positive number, got {h0!r}")
    label = "2023 eq 19: H0 G(s), H0 = a4/b" if h0 is None else f"2023 eq 19: H0 G(s), H0 = {h:g}"
    return ReferenceModel(np.array([h * b]), a.copy(), dt, label=label)


def as_reference_model(
    model: ReferenceModel | tuple[ArrayLike, ArrayLike], dt: float
) -> ReferenceModel:
    """A :class:`ReferenceModel`, or a user ``(num, den)`` pair turned into one."""
    if isinstance(model, ReferenceModel):
        return model
    num, den = model
    return ReferenceModel(np.asarray(num, dtype=float), np.asarray(den, dtype=float), dt)
