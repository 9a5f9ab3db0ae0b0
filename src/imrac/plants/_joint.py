"""Third-order joint model b / (a1 s^3 + a2 s^2 + a3 s + a4) and the papers' presets."""

from __future__ import annotations

import math
import re
import reprlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..papers import TABLE1_2019, TABLE2_2023, PrintedTable
from ..stability._poles import poles

FloatArray = NDArray[np.float64]

__all__ = [
    "COEFFICIENT_RANGE",
    "PRESETS",
    "PRESET_SOURCES",
    "JointModel",
    "PlantError",
    "as_joint_model",
    "get_preset",
    "preset_family",
]


class PlantError(InputError):
    """A plant description that cannot be used (bad coefficient, unknown preset, wrong order)."""


COEFFICIENT_RANGE = (1e-12, 1e12)
"""Accepted magnitude of every joint-model coefficient.  The papers' models span 1e-3 to 60;
beyond these limits the closed-loop polynomial (coefficient x gain products, ratios of the
leading and trailing coefficients) leaves the floating-point range, so such a value can only
be a typing error, and it is refused here rather than as an overflow deep in a simulation."""


@dataclass(frozen=True)
class JointModel:
    """Linear joint model ``theta(s)/U(s) = b / (a1 s^3 + a2 s^2 + a3 s + a4)``.

    Input is the motor voltage in V, output the joint angle in rad (2019 eq 15/21,
    2023 eq 2).  All five coefficients must be finite and strictly positive, as both
    papers state for their identified models (positivity is necessary for stability, not
    sufficient: see :meth:`is_stable`).

    Parameters
    ----------
    b : float
        Numerator gain, rad s^-3 V^-1 scaled by the denominator normalisation.
    a1, a2, a3, a4 : float
        Denominator coefficients, highest power of ``s`` first.
    name : str, optional
        Label used in tables and plots.

    Examples
    --------
    >>> hip = JointModel(26.4499, 0.001, 0.2362, 1.606, 4.6603, name="hip")
    >>> round(hip.dc_gain, 4)
    5.6756
    """

    b: float
    a1: float
    a2: float
    a3: float
    a4: float
    name: str = ""

    def __post_init__(self) -> None:
        for field in ("b", "a1", "a2", "a3", "a4"):
            value = getattr(self, field)
            try:
                fval = float(value)
            except (TypeError, ValueError):
                raise PlantError(f"plant coefficient {field} is not a number: {value!r}") from None
            if not math.isfinite(fval):
                raise PlantError(f"plant coefficient {field} is not finite: {value!r}")
            if fval <= 0.0:
                raise PlantError(f"plant coefficient {field} must be positive, got {fval:g}")
            lo, hi = COEFFICIENT_RANGE
            if not lo <= fval <= hi:
                raise PlantError(
                    f"plant coefficient {field} = {fval:g} is outside [{lo:g}, {hi:g}]"
                )
            object.__setattr__(self, field, fval)

    # -- transfer function ---------------------------------------------------------------
    @property
    def num(self) -> FloatArray:
        """Numerator coefficients, highest power first (``[b]``)."""
        return np.array([self.b])

    @property
    def den(self) -> FloatArray:
        """Denominator coefficients ``[a1, a2, a3, a4]``, highest power first."""
        return np.array([self.a1, self.a2, self.a3, self.a4])

    @property
    def coefficients(self) -> FloatArray:
        """``[b, a1, a2, a3, a4]``."""
        return np.array([self.b, self.a1, self.a2, self.a3, self.a4])

    @property
    def dc_gain(self) -> float:
        """Static gain ``b / a4`` in rad/V."""
        return self.b / self.a4

    def poles(self) -> NDArray[np.complex128]:
        """Open-loop poles (rad/s), sorted by real part, fastest first."""
        return poles(self.den)

    def is_stable(self) -> bool:
        """True when every open-loop pole has a negative real part.

        Positive coefficients alone do not guarantee it: a third-order polynomial is
        Hurwitz only if also ``a2 a3 > a1 a4``.
        """
        return bool(np.all(self.poles().real < 0.0))

    def state_space(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Controllable-canonical realisation with physical states.

        The state is ``x = [theta, dtheta/dt, d2theta/dt2]`` (rad, rad/s, rad/s^2), so the
        first state *is* the joint angle and the realisation can be initialised from an
        encoder reading.

        Returns
        -------
        A, B, C, D : ndarray
            ``dx/dt = A x + B u``, ``theta = C x + D u``; shapes (3,3), (3,1), (1,3), (1,1).
        """
        A, B, C = joint_state_space(np.array([self.b]), self.den[None, :])
        return A[0], B[0][:, None], C[None, :], np.zeros((1, 1))

    def frequency_response(self, omega: FloatArray) -> NDArray[np.complex128]:
        """``G(j omega)`` for angular frequencies ``omega`` in rad/s."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.asarray(self.b / np.polyval(self.den, s), dtype=np.complex128)

    def with_name(self, name: str) -> JointModel:
        """Same coefficients, new label."""
        return JointModel(self.b, self.a1, self.a2, self.a3, self.a4, name=name)

    def scaled(self, factors: Sequence[float]) -> JointModel:
        """Coefficients multiplied element-wise by ``factors`` (``[b, a1, a2, a3, a4]``)."""
        f = np.asarray(factors, dtype=float)
        if f.shape != (5,):
            raise PlantError("scaled() needs five factors for [b, a1, a2, a3, a4]")
        return JointModel.from_coefficients(self.coefficients * f, name=self.name)

    @classmethod
    def from_coefficients(cls, coefficients: ArrayLike, name: str = "") -> JointModel:
        """Build from ``[b, a1, a2, a3, a4]``."""
        c = np.asarray(coefficients, dtype=float).ravel()
        if c.shape != (5,):
            raise PlantError(
                f"a joint model has five coefficients [b, a1, a2, a3, a4]; got {c.size}"
            )
        return cls(float(c[0]), float(c[1]), float(c[2]), float(c[3]), float(c[4]), name=name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description: coefficients, poles, DC gain."""
        poles = self.poles()
        return {
            "name": self.name,
            "b": self.b,
            "a": [self.a1, self.a2, self.a3, self.a4],
            "poles": [[float(p.real), float(p.imag)] for p in poles],
            "dc_gain_rad_per_v": self.dc_gain,
        }

    def __str__(self) -> str:
        return f"{self.b:g} / ({self.a1:g} s^3 + {self.a2:g} s^2 + {self.a3:g} s + {self.a4:g})"


def joint_state_space(b: FloatArray, den: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Batched realisation of ``b / (a1 s^3 + a2 s^2 + a3 s + a4)`` with state
    ``[theta, theta', theta'']``.

    Parameters
    ----------
    b : ndarray (N,)
    den : ndarray (N, 4)

    Returns
    -------
    A : ndarray (N, 3, 3), B : ndarray (N, 3), C : ndarray (3,)
    """
    n = b.shape[0]
    a1, a2, a3, a4 = (den[:, j] for j in range(4))
    A = np.zeros((n, 3, 3))
    A[:, 0, 1] = 1.0
    A[:, 1, 2] = 1.0
    A[:, 2, 0] = -a4 / a1
    A[:, 2, 1] = -a3 / a1
    A[:, 2, 2] = -a2 / a1
    B = np.zeros((n, 3))
    B[:, 2] = b / a1
    return A, B, np.array([1.0, 0.0, 0.0])


# Coefficients exactly as printed (typed in once, in :mod:`imrac.papers`): 2019 paper Table 1,
# 2023 paper Table 2.
_PRINTED_MODELS: Mapping[str, PrintedTable[str, tuple[float, float, float, float, float]]] = {
    "amiri2019": TABLE1_2019,
    "amiri2023": TABLE2_2023,
}
PRESETS: Mapping[str, JointModel] = {
    f"{family}:{joint}": JointModel(*coefficients, name=f"{family}:{joint}")
    for family, table in _PRINTED_MODELS.items()
    for joint, coefficients in table.items()
}

PRESET_SOURCES: Mapping[str, str] = {
    f"{family}:{joint}": f"{table.source.paper}, {table.source.where}"
    for family, table in _PRINTED_MODELS.items()
    for joint in table
}


def get_preset(name: str) -> JointModel:
    """Look up a preset by name (``amiri2019:hip`` ...).

    Raises
    ------
    PlantError
        If the name is not a preset; the message lists the known names.
    """
    try:
        return PRESETS[name]
    except KeyError:
        known = ", ".join(PRESETS)
        raise PlantError(f"unknown plant {reprlib.repr(name)}; known presets: {known}") from None


def preset_family(family: str) -> dict[str, JointModel]:
    """Both joints of a preset family: ``preset_family("amiri2023")`` -> {"hip": .., "knee": ..}."""
    out = {k.split(":", 1)[1]: v for k, v in PRESETS.items() if k.split(":", 1)[0] == family}
    if not out:
        fams = sorted({k.split(":", 1)[0] for k in PRESETS})
        raise PlantError(f"unknown plant family {reprlib.repr(family)}; known: {', '.join(fams)}")
    return out


def _from_num_den(num: ArrayLike, den: ArrayLike, name: str) -> JointModel:
    n = np.trim_zeros(np.atleast_1d(np.asarray(num, dtype=float)), "f")
    d = np.trim_zeros(np.atleast_1d(np.asarray(den, dtype=float)), "f")
    if n.size != 1:
        raise PlantError(
            f"a joint model has a constant numerator; got numerator of order {n.size - 1}"
        )
    if d.size != 4:
        raise PlantError(f"a joint model has a third-order denominator; got order {d.size - 1}")
    return JointModel.from_coefficients(np.concatenate([n, d]), name=name)


def is_num_den_pair(obj: object) -> bool:
    """True for ``(num, den)``: two numeric coefficient sequences (not two plants)."""
    if not (isinstance(obj, tuple | list) and len(obj) == 2):
        return False
    for part in obj:
        arr = np.asarray(part) if isinstance(part, list | tuple | np.ndarray) else None
        if arr is None or arr.dtype.kind not in "iuf" or arr.ndim != 1:
            return False
    return True


def as_joint_model(plant: object, name: str = "") -> JointModel:
    """Coerce a plant description to :class:`JointModel`.

    Accepts a :class:`JointModel`, a preset name, a ``(num, den)`` pair, or a SISO
    ``control.TransferFunction`` (python-control) with constant numerator and third-order
    denominator.  python-control is never imported here: the object is recognised by
    its ``num``/``den`` attributes.

    Raises
    ------
    PlantError
        If the description cannot be turned into a valid joint model.
    """
    if isinstance(plant, JointModel):
        return plant
    if isinstance(plant, str):
        return get_preset(plant)
    if hasattr(plant, "num") and hasattr(plant, "den") and hasattr(plant, "ninputs"):
        tf: Any = plant
        if tf.ninputs != 1 or tf.noutputs != 1:
            raise PlantError("a joint model must be SISO (one voltage in, one angle out)")
        if getattr(tf, "dt", 0) not in (0, None):
            raise PlantError("a joint model must be a continuous-time transfer function")
        num = np.asarray(tf.num[0][0], dtype=float)
        den = np.asarray(tf.den[0][0], dtype=float)
        label = str(getattr(tf, "name", "") or "")
        if re.fullmatch(r"sys\[\d+\]", label):  # python-control's automatic name
            label = ""
        return _from_num_den(num, den, name or label)
    if is_num_den_pair(plant):
        pair: Any = plant
        return _from_num_den(pair[0], pair[1], name)
    raise PlantError(f"cannot interpret {type(plant).__name__} as a joint model")
