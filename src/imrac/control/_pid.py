"""Fixed-gain controllers: parallel PID (2019 eq 26) and the PD-type law (2023 eqs 3-6).

There is one discrete PID core, :func:`pid_step`.  The PD-type law
``u = K (e + Lambda de/dt)`` is the same core with ``Kp = K``, ``Ki = 0``,
``Kd = K Lambda``; the adaptive controllers (which change the gains every sample) call the
same core with their current gains, so the simulator and the real-time loop run one piece
of arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ..defaults import SUPPLY_V
from ..errors import InputError
from ._kernels import PID_CODE, pid_core, pid_core_batch

FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_GAIN",
    "PD",
    "PID",
    "ControllerError",
    "LinearController",
    "PIDState",
    "StatefulController",
    "pid_step",
]


class ControllerError(InputError):
    """Controller settings that cannot be used (unknown gain name, NaN gain, bad period)."""


MAX_GAIN = 1e9
"""Largest accepted gain magnitude (any PD/PID gain).  Tuned joint gains are below 100; a
gain of 1e9 on a 12 V motor is already a relay, and beyond it the closed-loop polynomial
(gain x plant coefficient products) leaves the floating-point range."""


class PIDState(NamedTuple):
    """Explicit state of the discrete PID core (arrays broadcast with the gains).

    Attributes
    ----------
    integral : ndarray
        Running integral of the error, rad s.
    prev_error : ndarray
        Error at the previous sample, rad.
    derivative : ndarray
        Filtered error derivative, rad/s.
    """

    integral: FloatArray
    prev_error: FloatArray
    derivative: FloatArray


@runtime_checkable
class StatefulController(Protocol):
    """What the simulator and the real-time loop need from any controller."""

    @property
    def dt(self) -> float:
        """Control period in s."""
        ...

    def initial_state(self, shape: tuple[int, ...]) -> Any:
        """State before the first sample, for reference/measurement arrays of ``shape``."""
        ...

    def step(
        self, state: Any, reference: FloatArray, measurement: FloatArray
    ) -> tuple[FloatArray, Any]:
        """One control period: returns the command voltage and the next state."""
        ...


@runtime_checkable
class LinearController(Protocol):
    """A controller that also has an ideal continuous transfer function C(s)."""

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Batched ``(num, den)`` of the ideal C(s), coefficients highest power first."""
        ...

    @property
    def batch_size(self) -> int:
        """Number of gain sets."""
        ...


def pid_step(
    kp: FloatArray,
    ki: FloatArray,
    kd: FloatArray,
    state: PIDState,
    error: FloatArray,
    *,
    dt: float,
    filter_s: float,
    u_max: float | None,
) -> tuple[FloatArray, PIDState]:
    """One sample of the discrete parallel PID ``u = Kp e + Ki int(e) + Kd de/dt``.

    Any batch shape (all arguments broadcast); the arithmetic is
    :func:`imrac.control._kernels.pid_core`, the same compiled code the compiled loop runs.

    The integral uses the backward-Euler rule (the current error counts at once, matching
    the continuous integrator's steady state), the derivative a first-order filter
    ``s / (T_f s + 1)`` discretised by backward Euler (stable for any ``T_f >= 0``;
    ``T_f = 0`` is the plain backward difference).  Anti-windup by conditional
    integration: while the unclamped command is beyond ``u_max`` and the error would drive
    it further out, the integral is held.

    Parameters
    ----------
    kp, ki, kd : ndarray
        Gains (V/rad, V/(rad s), V s/rad), broadcast with ``error``.
    state : PIDState
        State from the previous sample (or ``PID.initial_state``).
    error : ndarray
        ``reference - measurement`` in rad.
    dt : float
        Control period in s.
    filter_s : float
        Derivative filter time constant ``T_f`` in s.
    u_max : float or None
        Actuator limit used for anti-windup (``None`` disables it).

    Returns
    -------
    u : ndarray
        Unclamped command in V (saturation belongs to the actuator chain).
    state : PIDState
        Next state.
    """
    if np.ndim(error) == 0 and np.ndim(state.integral) == 0 and np.ndim(kp) == 0:
        # One member, as the real-time loop calls it: no broadcasting machinery.
        s1 = np.array([state.integral, state.prev_error, state.derivative], dtype=np.float64)
        u1 = pid_core(
            float(kp), float(ki), float(kd), s1, 0, float(error), float(dt), float(filter_s),
            np.inf if u_max is None else float(u_max),
        )  # fmt: skip
        return np.float64(u1), PIDState(s1[0], s1[1], s1[2])  # type: ignore[return-value]
    kp_, ki_, kd_, integ, prev, deriv, e = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (kp, ki, kd, *state, error))
    )
    shape = e.shape
    S = np.stack([integ, prev, deriv], axis=-1).reshape(-1, 3)  # a fresh copy
    u = pid_core_batch(
        np.array(kp_, dtype=np.float64).reshape(-1),
        np.array(ki_, dtype=np.float64).reshape(-1),
        np.array(kd_, dtype=np.float64).reshape(-1),
        S,
        np.array(e, dtype=np.float64).reshape(-1),
        float(dt),
        float(filter_s),
        np.inf if u_max is None else float(u_max),
    )
    return u.reshape(shape), PIDState(
        S[:, 0].reshape(shape), S[:, 1].reshape(shape), S[:, 2].reshape(shape)
    )


def _gain_array(name: str, value: ArrayLike) -> FloatArray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1:
        raise ControllerError(f"gain {name} must be a scalar or a 1-D batch")
    if not np.all(np.isfinite(arr)):
        raise ControllerError(f"gain {name} must be finite")
    big = np.abs(arr) > MAX_GAIN
    if np.any(big):
        raise ControllerError(
            f"gain {name} = {float(arr[np.argmax(big)]):g} is beyond ±{MAX_GAIN:g}"
        )
    return arr


class _ParallelCore:
    """What PID and PD share: the batch, the state layout and the step through ``pid_step``.

    Subclasses are frozen dataclasses that provide ``gains`` (equivalent parallel gains),
    ``dt``, ``derivative_filter_s``, ``u_max`` and ``_n``.
    """

    dt: float
    derivative_filter_s: float
    u_max: float | None
    _n: int

    @property
    def gains(self) -> tuple[FloatArray, FloatArray, FloatArray]:  # pragma: no cover
        raise NotImplementedError

    @property
    def batch_size(self) -> int:
        """Number of gain sets."""
        return self._n

    def initial_state(self, shape: tuple[int, ...]) -> PIDState:
        """Zero integral, zero previous error, zero derivative (the loop starts at rest)."""
        z = np.zeros(shape)
        return PIDState(z, z.copy(), z.copy())

    def kernel_specs(self, batch: int) -> tuple[int, FloatArray]:
        """``(code, P)`` with one parameter row per batch member, (batch, 6)."""
        if self._n not in (1, batch):
            raise ControllerError(f"{self._n} gain sets for a batch of {batch}")
        kp, ki, kd = (np.broadcast_to(g, (batch,)) for g in self.gains)
        umax = np.inf if self.u_max is None else float(self.u_max)
        P = np.empty((batch, 6))
        P[:, 0], P[:, 1], P[:, 2] = kp, ki, kd
        P[:, 3], P[:, 4], P[:, 5] = self.dt, self.derivative_filter_s, umax
        return PID_CODE, P

    def pack_state(self, state: PIDState) -> FloatArray:
        """State as rows ``[integral, prev_error, derivative]`` (n, 3)."""
        return np.stack([np.ravel(state.integral), np.ravel(state.prev_error),
                         np.ravel(state.derivative)], axis=-1)  # fmt: skip

    def step(
        self, state: PIDState, reference: FloatArray, measurement: FloatArray
    ) -> tuple[FloatArray, PIDState]:
        """One control period; see :func:`pid_step`."""
        error = np.asarray(reference, dtype=float) - np.asarray(measurement, dtype=float)
        kp, ki, kd = (_align(g, error) for g in self.gains)
        return pid_step(
            kp,
            ki,
            kd,
            state,
            error,
            dt=self.dt,
            filter_s=self.derivative_filter_s,
            u_max=self.u_max,
        )


@dataclass(frozen=True)
class PID(_ParallelCore):
    """Parallel PID ``C(s) = Kp + Ki/s + Kd s`` (2019 eq 26), batched over gain sets.

    Parameters
    ----------
    kp, ki, kd : float or array_like (N,)
        Gains; arrays give a batch of ``N`` controllers.
    dt : float
        Control period in s (used by :meth:`step`; the ideal transfer function ignores it).
    derivative_filter_s : float
        Time constant of the derivative filter in s (default 2 ms: cut-off 500 rad/s, above
        the joints' electrical poles yet well below the 1 kHz Nyquist frequency).
    u_max : float or None
        Actuator limit for anti-windup in V (default 12 V, the papers' supply).

    Examples
    --------
    >>> c = PID(5.2522, 9.9557, 0.3898)
    >>> num, den = c.transfer_function()
    >>> num.tolist(), den.tolist()
    ([[0.3898, 5.2522, 9.9557]], [[1.0, 0.0]])
    """

    kp: FloatArray | float
    ki: FloatArray | float
    kd: FloatArray | float
    dt: float = 1e-3
    derivative_filter_s: float = 2e-3
    u_max: float | None = SUPPLY_V
    _n: int = field(init=False, repr=False, default=1)

    def __post_init__(self) -> None:
        gains = {k: _gain_array(k, getattr(self, k)) for k in ("kp", "ki", "kd")}
        try:
            shaped = np.broadcast_arrays(*gains.values())
        except ValueError:
            raise ControllerError("gain batches have different lengths") from None
        for k, v in zip(gains, shaped, strict=True):
            object.__setattr__(self, k, np.array(v, dtype=float))
        object.__setattr__(self, "_n", int(shaped[0].shape[0]))
        _check_timing(self.dt, self.derivative_filter_s, self.u_max)

    @property
    def gains(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(Kp, Ki, Kd)`` arrays of shape (N,)."""
        return np.asarray(self.kp), np.asarray(self.ki), np.asarray(self.kd)

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Ideal ``C(s) = (Kd s^2 + Kp s + Ki) / s`` (2019 eq 27, corrected) as batched arrays."""
        kp, ki, kd = self.gains
        num = np.column_stack([kd, kp, ki])
        den = np.tile([1.0, 0.0], (self._n, 1))
        return num, den

    def describe(self, index: int = 0) -> dict[str, float]:
        """Gains of one member of the batch, for reports."""
        kp, ki, kd = self.gains
        return {"Kp": float(kp[index]), "Ki": float(ki[index]), "Kd": float(kd[index])}


@dataclass(frozen=True)
class PD(_ParallelCore):
    """PD-type law ``u = K (e + Lambda de/dt)``, ``C(s) = K (1 + Lambda s)`` (2023 eqs 3-6).

    Runs on the same discrete core as :class:`PID` with ``Kp = K``, ``Ki = 0``,
    ``Kd = K Lambda``.

    Examples
    --------
    >>> c = PD(1.6017, 2.1741)
    >>> num, den = c.transfer_function()
    >>> num.round(6).tolist(), den.tolist()
    ([[3.482256, 1.6017]], [[1.0]])
    """

    K: FloatArray | float
    Lambda: FloatArray | float
    dt: float = 1e-3
    derivative_filter_s: float = 2e-3
    u_max: float | None = SUPPLY_V
    _n: int = field(init=False, repr=False, default=1)

    def __post_init__(self) -> None:
        k = _gain_array("K", self.K)
        lam = _gain_array("Lambda", self.Lambda)
        try:
            k, lam = np.broadcast_arrays(k, lam)
        except ValueError:
            raise ControllerError("gain batches have different lengths") from None
        object.__setattr__(self, "K", np.array(k, dtype=float))
        object.__setattr__(self, "Lambda", np.array(lam, dtype=float))
        object.__setattr__(self, "_n", int(k.shape[0]))
        _check_timing(self.dt, self.derivative_filter_s, self.u_max)

    @property
    def gains(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Equivalent parallel gains ``(Kp, Ki, Kd) = (K, 0, K Lambda)``."""
        k = np.asarray(self.K)
        return k, np.zeros_like(k), k * np.asarray(self.Lambda)

    def transfer_function(self) -> tuple[FloatArray, FloatArray]:
        """Ideal ``C(s) = K Lambda s + K`` as batched arrays."""
        k = np.asarray(self.K)
        return np.column_stack([k * np.asarray(self.Lambda), k]), np.ones((self._n, 1))

    def describe(self, index: int = 0) -> dict[str, float]:
        """Gains of one member of the batch, for reports."""
        return {
            "K": float(np.asarray(self.K)[index]),
            "Lambda": float(np.asarray(self.Lambda)[index]),
        }


def _align(gain: FloatArray, signal: FloatArray) -> FloatArray:
    """Gains are a batch along the signal's *leading* axis (one gain set per batch member);
    trailing signal axes (e.g. joints) share that member's gains."""
    if gain.size == 1:
        return gain.reshape(())
    return gain.reshape(gain.shape + (1,) * (signal.ndim - 1))


def _check_timing(dt: float, filter_s: float, u_max: float | None) -> None:
    check_period(dt, ControllerError)
    if not (np.isfinite(filter_s) and filter_s >= 0):
        raise ControllerError(f"derivative filter time constant must be >= 0, got {filter_s!r}")
    if u_max is not None and not (np.isfinite(u_max) and u_max > 0):
        raise ControllerError(f"u_max must be a positive voltage, got {u_max!r}")
