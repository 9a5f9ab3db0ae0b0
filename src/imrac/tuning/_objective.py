"""Tuning objective: integral criterion of the unit-step error for a batch of gain vectors."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..control._factory import CONTROLLER_GAINS, make_controller
from ..control._pid import MAX_GAIN
from ..defaults import SUPPLY_V
from ..errors import InputError
from ..plants._batch import PlantBatch, as_plant_batch
from ..plants._chain import ActuatorChain
from ..sim._closed_loop import CRITERIA, Criterion, criterion_cost, sample_times, step_costs
from ..sim._sampled import DIVERGED_RAD, ZOHPlant, simulate_loop

FloatArray = NDArray[np.float64]
ControllerKind = Literal["pd", "pid"]

__all__ = ["Bounds", "StepObjective", "TuningError", "default_bounds"]

_SATURATED_CHUNK = 500
"""Candidates simulated together in the saturated loop (as :func:`step_costs` chunks)."""


class TuningError(InputError):
    """Tuning settings that cannot be used (bad bounds, population, iterations, method)."""


@dataclass(frozen=True)
class Bounds:
    """Box bounds on the gain vector, one ``(lo, hi)`` per gene, in the controller's order.

    Parameters
    ----------
    lower, upper : array_like (d,)
        Bounds per gene; every ``lo <= hi`` and finite.
    names : tuple of str
        Gene names (``("K", "Lambda")`` or ``("Kp", "Ki", "Kd")``).
    """

    lower: FloatArray
    upper: FloatArray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        lo = np.atleast_1d(np.asarray(self.lower, dtype=float))
        hi = np.atleast_1d(np.asarray(self.upper, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 1 or lo.size != len(self.names):
            raise TuningError(
                f"bounds need one (lo, hi) pair per gain {', '.join(self.names)}; "
                f"got {lo.size} lower and {hi.size} upper values"
            )
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise TuningError("bounds must be finite")
        if np.any(np.abs(lo) > MAX_GAIN) or np.any(np.abs(hi) > MAX_GAIN):
            # Refused here, before a search whose first candidate the controller would refuse.
            raise TuningError(f"bounds must lie within ±{MAX_GAIN:g} (the largest gain)")
        for n, a, b in zip(self.names, lo, hi, strict=True):
            if a > b:
                raise TuningError(f"bounds for {n}: lower {a:g} is above upper {b:g}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        """Number of genes."""
        return int(self.lower.size)

    @property
    def span(self) -> FloatArray:
        """``upper - lower`` per gene."""
        return np.asarray(self.upper - self.lower)

    def clip(self, x: FloatArray) -> FloatArray:
        """Project a population (n, d) into the box."""
        return np.clip(x, self.lower, self.upper)

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` points drawn uniformly in the box, shape (n, d)."""
        return self.lower + rng.random((n, self.dim)) * self.span

    def as_dict(self) -> dict[str, list[float]]:
        """``{gene: [lo, hi]}`` for reports."""
        return {
            n: [float(a), float(b)]
            for n, a, b in zip(self.names, self.lower, self.upper, strict=True)
        }


def default_bounds(kind: ControllerKind) -> Bounds:
    """Search box used when none is given.

    The papers do not print theirs.  PD: ``K in [0, 10]`` V/rad, ``Lambda in [0, 25]`` s,
    which contains both printed optima (2023 Tables 3-4: K up to 6.94, Lambda up to 22.4).
    PID: ``Kp in [0, 30]``, ``Ki in [0, 60]``, ``Kd in [0, 2]``, which contains the 2019
    Table 2 gains and the Z-N gains of both 2019 plants.
    """
    if kind == "pd":
        return Bounds(np.array([0.0, 0.0]), np.array([10.0, 25.0]), ("K", "Lambda"))
    if kind == "pid":
        return Bounds(np.array([0.0, 0.0, 0.0]), np.array([30.0, 60.0, 2.0]), ("Kp", "Ki", "Kd"))
    raise TuningError(f"unknown controller {kind!r}; known: pd, pid")


@dataclass
class StepObjective:
    """Integral criterion of the unit-step error as a function of a gain population.

    Called with a population ``x`` of shape (n, d) it returns n objective values in one
    batched call of the engine.  Unstable or diverging candidates get ``penalty`` (finite, so
    every optimiser can rank them), never NaN or inf.

    Parameters
    ----------
    plant : plant
        Anything :func:`imrac.plants.as_plant_batch` takes (one plant).
    kind : {"pd", "pid"}
        Controller whose gains the genes are (order :data:`imrac.control.CONTROLLER_GAINS`).
    criterion : {"itae", "iae", "ise", "itse"}
        2023 eqs 7-8 use ITAE.
    t_end, dt : float
        Horizon and sample period in s (default 10 s, 1 ms as in the paper's setting).
    saturate : bool
        False (the papers' setting): the ideal continuous loop, view (a).  True
        (actuator-aware): the sampled loop with the motor's ``±v_max`` saturation (no PWM
        quantisation, so the objective stays smooth) and anti-windup at the same limit.
    v_max : float
        Supply voltage for ``saturate`` (12 V).
    penalty : float
        Value for unstable candidates; default ``1e6``, far above any stable ITAE over 10 s
        (a unit error for 10 s gives 50).

    Attributes
    ----------
    evaluations : int
        Candidates evaluated so far.
    """

    plant: object
    kind: ControllerKind = "pd"
    criterion: Criterion = "itae"
    t_end: float = 10.0
    dt: float = 1e-3
    saturate: bool = False
    v_max: float = SUPPLY_V
    penalty: float = 1e6
    evaluations: int = field(default=0, init=False)
    _plants: PlantBatch = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in CONTROLLER_GAINS:
            raise TuningError(f"unknown controller {self.kind!r}; known: pd, pid")
        if self.criterion not in CRITERIA:
            raise TuningError(f"unknown objective {self.criterion!r}; known: {', '.join(CRITERIA)}")
        if not (np.isfinite(self.penalty) and self.penalty > 0):
            raise TuningError("penalty must be a finite positive number")
        sample_times(self.t_end, self.dt)  # validates the grid
        self._plants = as_plant_batch(self.plant)
        if self._plants.size != 1:
            raise TuningError("tuning works on one plant at a time")

    @property
    def names(self) -> tuple[str, ...]:
        """Gene names in order."""
        return CONTROLLER_GAINS[self.kind]

    def gains(self, x: ArrayLike) -> dict[str, FloatArray]:
        """Population (n, d) -> ``{gain name: (n,) array}``."""
        arr = np.atleast_2d(np.asarray(x, dtype=float))
        if arr.shape[1] != len(self.names):
            raise TuningError(
                f"{self.kind} has {len(self.names)} gains, got vectors of {arr.shape[1]}"
            )
        return {n: arr[:, j] for j, n in enumerate(self.names)}

    def __call__(self, x: ArrayLike) -> FloatArray:
        """Objective of every row of ``x`` (n, d), one batch call."""
        g = self.gains(x)
        n = next(iter(g.values())).size
        if self.saturate and n > _SATURATED_CHUNK:
            # The sampled loop keeps whole records (n x samples x signals): bounded memory.
            arr = np.atleast_2d(np.asarray(x, dtype=float))
            return np.concatenate(
                [self(arr[i : i + _SATURATED_CHUNK]) for i in range(0, n, _SATURATED_CHUNK)]
            )
        self.evaluations += n
        if not self.saturate:
            ctrl = make_controller(self.kind, g, dt=self.dt)
            cost, _ = step_costs(
                self._plants,
                ctrl,
                criterion=self.criterion,
                t_end=self.t_end,
                dt=self.dt,
                unstable_cost=self.penalty,
            )
            return np.minimum(cost, self.penalty)
        return self._saturated(g, n)

    def _saturated(self, g: dict[str, FloatArray], n: int) -> FloatArray:
        # The sampled loop the motor runs, with its voltage limit: bounded input, so a
        # "bad" candidate shows up as a large (or diverging) error, not as an unstable pole.
        ctrl = make_controller(self.kind, g, dt=self.dt, u_max=self.v_max)
        times = sample_times(self.t_end, self.dt)
        plant = ZOHPlant(self._plants.broadcast_to(n), self.dt)
        with np.errstate(over="ignore", invalid="ignore"):
            rec = simulate_loop(
                plant,
                ctrl,
                np.ones(times.size),
                batch=n,
                actuator=ActuatorChain(v_max=self.v_max, pwm_bits=None),
            )
            e = 1.0 - rec.angle[:, :, 0].T
            cost = criterion_cost(times, e, self.criterion)
        bad = ~np.isfinite(cost) | np.any(np.abs(rec.angle[:, :, 0]) > DIVERGED_RAD, axis=0)
        return np.where(bad, self.penalty, np.minimum(cost, self.penalty))
