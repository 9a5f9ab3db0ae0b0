"""One entry point for every tuning method, with a common result."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._choices import METHODS as METHODS
from .._choices import Method as Method
from ..sim._closed_loop import Criterion
from ._objective import Bounds, ControllerKind, StepObjective, TuningError, default_bounds
from ._optimise import GAOptions, PSOOptions, differential_evolution, ga, pso
from ._zn import relay_autotune, ultimate_gain_search, zn_pd_gains, zn_pid_gains

FloatArray = NDArray[np.float64]

__all__ = ["METHODS", "TuningResult", "tune"]


@dataclass(frozen=True)
class TuningResult:
    """Gains found by one method, scored on the common objective.

    Attributes
    ----------
    method : str
    controller : {"pd", "pid"}
    gains : dict
        Gain name -> value.
    objective : float
        Objective of ``gains`` (for zn/relay: the objective they score, for comparison).
    criterion : str
    saturate : bool
        True when the objective is the actuator-aware (±v_max) sampled loop.
    evaluations : int
        Candidate evaluations of the objective (for zn: step responses simulated).
    wall_time_s : float
    history : ndarray
        Best objective per iteration (GA/PSO/DE); a single entry for zn/relay.
    bounds : dict or None
        Search box of GA/PSO/DE.
    extra : dict
        Method-specific results (``kcr``, ``tu_s``, ``kcr_analytic``, ``tu_analytic_s``...).
    """

    method: str
    controller: str
    gains: dict[str, float]
    objective: float
    criterion: str
    saturate: bool
    evaluations: int
    wall_time_s: float
    history: FloatArray
    bounds: dict[str, list[float]] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (``--json`` of ``imrac tune``)."""
        out: dict[str, Any] = {
            "method": self.method,
            "controller": self.controller,
            "gains": dict(self.gains),
            "objective": self.objective,
            "criterion": self.criterion,
            "saturate": self.saturate,
            "evaluations": self.evaluations,
            "wall_time_s": self.wall_time_s,
            "history": [float(v) for v in self.history],
            "bounds": self.bounds,
        }
        out.update(self.extra)
        return out


def tune(
    plant: object,
    method: Method,
    *,
    controller: ControllerKind = "pd",
    criterion: Criterion = "itae",
    t_end: float = 10.0,
    dt: float = 1e-3,
    saturate: bool = False,
    bounds: Bounds | None = None,
    rng: np.random.Generator | None = None,
    ga_options: GAOptions | None = None,
    pso_options: PSOOptions | None = None,
    de_options: dict[str, Any] | None = None,
    zn_step: float = 0.01,
    progress: Callable[[int, int | None], None] | None = None,
) -> TuningResult:
    """Tune ``controller`` on ``plant`` with ``method``.

    Parameters
    ----------
    plant : plant
        One joint model (preset name, JointModel, control.TransferFunction...).
    method : {"zn", "relay", "ga", "pso", "de"}
        ``zn``: simulated ultimate-gain search + Z-N rule (2019); ``relay``: relay feedback +
        Z-N rule; ``ga``/``pso``: the 2023 optimisers; ``de``: scipy differential evolution.
    controller : {"pd", "pid"}
        For zn/relay with ``pd``, the Z-N PID is mapped by :func:`zn_pd_gains`.
    criterion, t_end, dt, saturate
        The objective (:class:`StepObjective`).
    bounds : Bounds, optional
        Search box for ga/pso/de (default :func:`default_bounds`).
    rng : numpy.random.Generator, optional
        Required for ga/pso/de (seeded: same seed, same result).
    progress : callable, optional
        ga/pso/de: called after each generation with ``(done, total)`` (``total`` None for
        de, whose iteration count is adaptive).

    Returns
    -------
    TuningResult
    """
    if method not in METHODS:
        raise TuningError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    objective = StepObjective(
        plant, controller, criterion=criterion, t_end=t_end, dt=dt, saturate=saturate
    )
    names = objective.names
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    box: Bounds | None = None
    if method in ("zn", "relay"):
        if method == "zn":
            zn = ultimate_gain_search(plant, step=zn_step, dt=dt)
            kcr, tu = zn.kcr, zn.tu_s
            extra = zn.to_dict()
            evaluations = zn.candidates
        else:
            rel = relay_autotune(plant, dt=dt)
            kcr, tu = rel.ku, rel.tu_s
            extra = rel.to_dict()
            evaluations = 2  # the amplitude probe and the experiment
        extra.pop("gains", None)
        extra["zn_pid_gains"] = zn_pid_gains(kcr, tu)
        gains = zn_pd_gains(kcr, tu) if controller == "pd" else extra["zn_pid_gains"]
        vec = np.array([[gains[n] for n in names]])
        value = float(objective(vec)[0])
        history = np.array([value])
        wall = time.perf_counter() - t0
        return TuningResult(
            method, controller, gains, value, criterion, saturate, evaluations, wall, history,
            None, extra,
        )  # fmt: skip
    if rng is None:
        raise TuningError(f"{method} needs rng=numpy.random.default_rng(seed)")
    box = bounds if bounds is not None else default_bounds(controller)
    if box.names != names:
        raise TuningError(f"bounds are for {box.names}, the {controller} gains are {names}")
    search: Any = objective
    if progress is not None:
        # One objective call evaluates one generation (GA) / iteration (PSO): count them.
        total = (
            (ga_options or GAOptions()).generations + 1 if method == "ga"
            else (pso_options or PSOOptions()).iterations + 1 if method == "pso" else None
        )  # fmt: skip
        calls = [0]

        def search(P: FloatArray) -> FloatArray:
            out = objective(P)
            calls[0] += 1
            progress(calls[0], total)
            return out

    if method == "ga":
        res = ga(search, box, rng, ga_options)
    elif method == "pso":
        res = pso(search, box, rng, pso_options)
    else:
        res = differential_evolution(search, box, rng, **(de_options or {}))
    gains = {n: float(v) for n, v in zip(names, res.x, strict=True)}
    extra = {"options": res.options, "at_bound": _at_bound(res.x, box)}
    return TuningResult(
        method, controller, gains, res.fun, criterion, saturate, res.evaluations,
        time.perf_counter() - t0, res.history, box.as_dict(), extra,
    )  # fmt: skip


def _at_bound(x: FloatArray, box: Bounds) -> list[str]:
    """Genes that ended on a bound: the optimum may lie outside the box."""
    tol = 1e-6 * np.maximum(box.span, 1.0)
    return [
        f"{n}={'upper' if abs(v - hi) <= t else 'lower'}"
        for n, v, lo, hi, t in zip(box.names, x, box.lower, box.upper, tol, strict=True)
        if abs(v - hi) <= t or abs(v - lo) <= t
    ]
