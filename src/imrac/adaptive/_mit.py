"""MIT-rule adaptive controllers of the two papers, with optional robust modifications.

Both run the fixed-gain PID core (:func:`imrac.control.pid_step`) with gains that change every
sample, and expose the explicit-state ``initial_state`` / ``step`` interface of every
controller, so the simulator and the real-time loop run the same arithmetic.

Per sample ``k`` (measurement ``y_k``, reference ``r_k``):

1. ``theta_m,k`` from the reference model state (the model's response up to ``r_{k-1}``);
   tracking error ``e'_k = y_k - theta_m,k`` (the papers' eq 33 / eq 13, written there as
   ``e-dot``: it is a model-following error, not a derivative);
2. command ``u_k`` from the current gains;
3. gains updated by the adaptation law (forward Euler over one period), then the optional
   robust modifications;
4. reference model and sensitivity filters advanced with ``r_k`` and ``e_k``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ..control._kernels import (
    MIT2019_CODE,
    MIT2023_CODE,
    controller_step,
    controller_step_batch,
)
from ..control._pid import PIDState
from ..defaults import SUPPLY_V
from ..plants._batch import as_plant_batch
from ._reference import (
    AdaptiveError,
    DiscreteFilter,
    FilterState,
    ReferenceModel,
)

FloatArray = NDArray[np.float64]

__all__ = ["MITPD2023", "MITPID2019", "AdaptiveOptions", "MITState", "check_rates"]

# The 1/Dm filter states are [z, dz, d2z, d3z]; the sensitivities to [Kp, Ki, Kd] are
# b [dz, z, d2z].
_SENS_ORDER = np.array([1, 0, 2])


@dataclass(frozen=True)
class AdaptiveOptions:
    """Robust modifications of the MIT rule (all off by default, as in the papers).

    Parameters
    ----------
    normalised : bool
        Divide the update by ``1 + nu * |phi|^2`` (``phi``: the regressor the error
        multiplies), which bounds the step for large signals (normalised MIT rule).
    nu : float
        Weight of the normalisation.
    lower, upper : array_like, optional
        Projection: gains are clipped to ``[lower, upper]`` after each update.
    leakage : float
        sigma-modification: ``- leakage * (gain - initial gain)`` is added to the gain rate,
        so gains drift back towards their initial (tuned) values instead of wandering.
    dead_zone : float
        No adaptation while ``|e'|`` is below this (rad): noise alone does not move gains.
    freeze_on_saturation : bool
        No adaptation while the command exceeds the controller's ``u_max`` (the motor cannot
        follow, so the error says nothing about the gains).
    """

    normalised: bool = False
    nu: float = 1.0
    lower: FloatArray | None = None
    upper: FloatArray | None = None
    leakage: float = 0.0
    dead_zone: float = 0.0
    freeze_on_saturation: bool = False

    def __post_init__(self) -> None:
        for name in ("nu", "leakage", "dead_zone"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise AdaptiveError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if v is not None:
                arr = np.asarray(v, dtype=float)
                if not np.all(np.isfinite(arr)):
                    raise AdaptiveError(f"projection bound {name} must be finite")
                object.__setattr__(self, name, arr)
        if self.lower is not None and self.upper is not None and np.any(self.lower > self.upper):
            raise AdaptiveError("projection bounds: lower is above upper")

    @classmethod
    def robust(cls, lower: ArrayLike, upper: ArrayLike, **kw: Any) -> AdaptiveOptions:
        """All modifications on with practical defaults and the given gain bounds."""
        base: dict[str, Any] = {
            "normalised": True,
            "nu": 1.0,
            "leakage": 0.05,
            "dead_zone": 1e-3,
            "freeze_on_saturation": True,
        }
        base.update(kw)
        return cls(
            lower=np.asarray(lower, dtype=float), upper=np.asarray(upper, dtype=float), **base
        )

    @property
    def any(self) -> bool:
        """True when at least one modification is on."""
        return bool(
            self.normalised
            or self.lower is not None
            or self.upper is not None
            or self.leakage > 0
            or self.dead_zone > 0
            or self.freeze_on_saturation
        )


@dataclass(frozen=True)
class MITState:
    """Explicit state of an MIT-rule controller: one flat vector per batch member.

    ``S`` has shape (*shape, n_state) in the kernel layout of :mod:`imrac.control._kernels`
    (gains, PID core, model output, reference-model states, sensitivity states), so a step
    hands it to the compiled kernel without repacking.  The properties are views.

    Attributes
    ----------
    S : ndarray (*shape, n_state)
    n_gains, n_model : int
    """

    S: FloatArray
    n_gains: int
    n_model: int

    @property
    def gains(self) -> FloatArray:
        """Current adaptive gains (*shape, n_gains)."""
        return self.S[..., : self.n_gains]

    @property
    def pid(self) -> PIDState:
        """State of the PID core."""
        c = self.n_gains
        return PIDState(self.S[..., c], self.S[..., c + 1], self.S[..., c + 2])

    @property
    def theta_m(self) -> FloatArray:
        """Reference model output at the last sample."""
        return self.S[..., self.n_gains + 3]

    @property
    def model(self) -> FilterState:
        """Reference model state."""
        c = self.n_gains + 4
        return FilterState(self.S[..., c : c + self.n_model])

    @property
    def sens(self) -> FilterState:
        """Sensitivity filter state (2019 law; empty for the 2023 law)."""
        return FilterState(self.S[..., self.n_gains + 4 + self.n_model :])

    def with_gains(self, gains: ArrayLike) -> MITState:
        """A copy with the gains replaced."""
        S = self.S.copy()
        S[..., : self.n_gains] = gains
        return MITState(S, self.n_gains, self.n_model)


def check_rates(value: ArrayLike, n: int, name: str = "adaptation gains") -> FloatArray:
    """The adaptation gains of an ``n``-gain law (one value for all, or ``n``), finite and
    >= 0: the one check of them, made by the law and by whatever builds one ahead of time
    (:class:`~imrac.experiments.GaitExperiment`).

    Raises
    ------
    AdaptiveError
        A wrong number of values, a non-finite or a negative value.

    Examples
    --------
    >>> check_rates([1.0, 0.5], 2)
    array([1. , 0.5])
    """
    raw = np.asarray(value, dtype=float)
    if raw.size not in (1, n):
        raise AdaptiveError(f"{name}: one value or {n} values expected, got {raw.size}")
    arr = np.broadcast_to(raw.reshape(-1) if raw.size == n else raw, (n,)).copy()
    if not np.all(np.isfinite(arr)):
        raise AdaptiveError(f"{name} must be finite")
    if np.any(arr < 0):
        raise AdaptiveError(f"adaptation gains must be >= 0; {name} = {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class _MITBase:
    reference: ReferenceModel
    initial_gains: FloatArray
    rates: FloatArray
    dt: float = 1e-3
    derivative_filter_s: float = 2e-3
    u_max: float | None = SUPPLY_V
    options: AdaptiveOptions = field(default_factory=AdaptiveOptions)
    _code: int = field(init=False, repr=False, compare=False, default=-1)
    _P: FloatArray = field(
        init=False, repr=False, compare=False, default_factory=lambda: np.zeros(0)
    )

    def _gain_names(self) -> tuple[str, ...]:  # pragma: no cover - overridden
        raise NotImplementedError

    def __post_init__(self) -> None:
        n = len(self._gain_names())
        raw = np.asarray(self.initial_gains, dtype=float)
        if raw.size not in (1, n):
            raise AdaptiveError(f"initial gains: one value or {n} values expected, got {raw.size}")
        g0 = np.broadcast_to(raw.reshape(-1) if raw.size == n else raw, (n,)).copy()
        if not np.all(np.isfinite(g0)):
            raise AdaptiveError("initial gains must be finite")
        object.__setattr__(self, "initial_gains", g0)
        object.__setattr__(self, "rates", check_rates(self.rates, n))
        object.__setattr__(self, "dt", check_period(self.dt, AdaptiveError))
        if abs(self.reference.dt - self.dt) > 1e-12:
            raise AdaptiveError("reference model and controller have different periods")
        for bound in (self.options.lower, self.options.upper):
            if bound is not None and np.asarray(bound).size not in (1, n):
                names = ", ".join(self._gain_names())
                raise AdaptiveError(f"projection bounds need one value or {n} values ({names})")

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Names of the adapted gains, in state order."""
        return self._gain_names()

    def _options_vector(self) -> FloatArray:
        o = self.options
        n = self.initial_gains.size
        lower = np.zeros(n) if o.lower is None else np.broadcast_to(o.lower, (n,))
        upper = np.zeros(n) if o.upper is None else np.broadcast_to(o.upper, (n,))
        head = [
            float(o.normalised), o.nu, o.leakage, o.dead_zone, float(o.freeze_on_saturation),
            float(o.lower is not None), float(o.upper is not None),
        ]  # fmt: skip
        return np.concatenate([head, lower, upper, self.initial_gains]).astype(np.float64)

    def _head(self) -> list[float]:
        umax = np.inf if self.u_max is None else float(self.u_max)
        return [self.dt, self.derivative_filter_s, umax, float(self.reference.filter.order)]

    def _model_vector(self) -> FloatArray:
        Ad, Bd, C = self.reference.filter.matrices
        return np.concatenate([Ad.reshape(-1), Bd, C])

    def _initial(self, shape: tuple[int, ...], n_sens: int) -> MITState:
        ng = self.initial_gains.size
        nm = self.reference.filter.order
        S = np.zeros((*shape, ng + 4 + nm + n_sens))
        S[..., :ng] = self.initial_gains
        return MITState(S, ng, nm)

    def kernel_specs(self, batch: int) -> tuple[int, FloatArray]:
        """``(code, P)`` for the compiled kernels, one (shared) row per batch member."""
        return self._code, np.broadcast_to(self._P, (batch, self._P.size))

    def pack_state(self, state: MITState) -> FloatArray:
        """State as kernel rows (n, n_state) (a copy)."""
        return np.array(state.S.reshape(-1, state.S.shape[-1]), dtype=np.float64)

    def step(
        self, state: MITState, reference: FloatArray, measurement: FloatArray
    ) -> tuple[FloatArray, MITState]:
        """One control period: the compiled kernel (:mod:`imrac.control._kernels`) on every
        batch member; the order of operations is in the module docstring."""
        if state.S.ndim == 1 and np.ndim(reference) == 0 and np.ndim(measurement) == 0:
            # One member, as the real-time loop calls it.
            S1 = state.S.copy()
            u1 = controller_step(self._code, self._P, S1, float(reference), float(measurement))
            return np.float64(u1), MITState(S1, state.n_gains, state.n_model)  # type: ignore[return-value]
        r = np.asarray(reference, dtype=np.float64)
        y = np.asarray(measurement, dtype=np.float64)
        shape = np.broadcast_shapes(state.S.shape[:-1], r.shape, y.shape)
        n_state = state.S.shape[-1]
        S = np.array(np.broadcast_to(state.S, (*shape, n_state)), dtype=np.float64)
        S = S.reshape(-1, n_state)
        u = controller_step_batch(
            self._code,
            self._P,
            S,
            np.array(np.broadcast_to(r, shape), dtype=np.float64).reshape(-1),
            np.array(np.broadcast_to(y, shape), dtype=np.float64).reshape(-1),
        )
        return u.reshape(shape), MITState(S.reshape(*shape, n_state), state.n_gains, state.n_model)

    def probe(self, state: MITState) -> dict[str, FloatArray]:
        """Signals worth logging each sample: the gains and the model output."""
        out = {name: state.gains[..., j] for j, name in enumerate(self.gain_names)}
        out["theta_m"] = state.theta_m
        return out


@dataclass(frozen=True)
class MITPID2019(_MITBase):
    """2019 MIT-rule PID (eqs 33-48): IMRAC when initialised from tuned gains, MRAC from zero.

    Gains ``[Kp, Ki, Kd]`` follow ``dK_j/dt = -gamma_j e' dtheta/dK_j`` with the sensitivity
    derivatives realised as filters on the loop error ``e = theta_d - theta`` (eqs 43-45):
    ``dtheta/dKp = b s/Dm e``, ``dtheta/dKi = b/Dm e``, ``dtheta/dKd = b s^2/Dm e``, where
    ``Dm`` is the reference model's (monic) denominator and ``b`` the plant's monic gain.  One
    fourth-order filter ``1/Dm`` gives all three: its states are ``z, z', z''``.

    Parameters
    ----------
    plant : plant
        The joint model the controller was designed for (its ``b``).
    reference : ReferenceModel
        Typically :func:`reference_model_2019` with the tuned gains.
    initial_gains : array_like (3,)
        ``[cp, ci, cd]`` (eqs 46-48).
    rates : array_like (3,)
        Adaptation gains ``[gamma_p, gamma_i, gamma_d]`` (>= 0).
    """

    plant: object = None
    _b: float = field(init=False, repr=False, compare=False, default=0.0)
    _sens: DiscreteFilter | None = field(init=False, repr=False, compare=False, default=None)

    def _gain_names(self) -> tuple[str, ...]:
        return ("Kp", "Ki", "Kd")

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.plant is None:
            raise AdaptiveError("MITPID2019 needs the plant it was designed for")
        batch = as_plant_batch(self.plant)
        if batch.size != 1:
            raise AdaptiveError("one joint model per controller")
        object.__setattr__(self, "_b", float(batch.b[0] / batch.den[0, 0]))
        dm = self.reference.monic_den
        if dm.size != 5:
            raise AdaptiveError("the 2019 law needs a fourth-order reference model (eq 34)")
        sens = DiscreteFilter(np.array([1.0]), dm, self.dt)
        object.__setattr__(self, "_sens", sens)
        As, Bs, _ = sens.matrices
        P = np.concatenate(
            [self._head(), self.rates, self._options_vector(), [self._b], self._model_vector(),
             As.reshape(-1), Bs]
        ).astype(np.float64)  # fmt: skip
        object.__setattr__(self, "_code", MIT2019_CODE)
        object.__setattr__(self, "_P", P)

    @property
    def _sensitivity(self) -> DiscreteFilter:
        assert self._sens is not None
        return self._sens

    def initial_state(self, shape: tuple[int, ...]) -> MITState:
        """Gains at their initial values, filters at rest."""
        return self._initial(shape, self._sensitivity.order)


@dataclass(frozen=True)
class MITPD2023(_MITBase):
    """2023 adaptation law (eqs 13-25) for ``u = K (e + Lambda de/dt)``.

    ``d beta/dt = -sigma' theta_m e'`` for ``beta = [K, Lambda]`` (eq 24), with one rate per
    gain (``rates = [sigma'_K, sigma'_Lambda]``); ``beta_0`` from GA/PSO (IMRAC), from Z-N
    (IMRAC-ZN) or zero (MRAC).  Eq 24 is the MIT rule for a feed-forward gain (its regressor
    is ``theta_m``, eq 22), applied by the paper to both PD gains alike.

    Parameters
    ----------
    reference : ReferenceModel
        Typically :func:`reference_model_2023` (``H0 G``).
    initial_gains : array_like (2,)
        ``[K0, Lambda0]``.
    rates : array_like (2,)
        ``[sigma'_K, sigma'_Lambda]`` (>= 0).
    """

    def _gain_names(self) -> tuple[str, ...]:
        return ("K", "Lambda")

    def __post_init__(self) -> None:
        super().__post_init__()
        P = np.concatenate(
            [self._head(), self.rates, self._options_vector(), self._model_vector()]
        ).astype(np.float64)
        object.__setattr__(self, "_code", MIT2023_CODE)
        object.__setattr__(self, "_P", P)

    def initial_state(self, shape: tuple[int, ...]) -> MITState:
        """Gains at ``beta_0``, model at rest."""
        return self._initial(shape, 0)
