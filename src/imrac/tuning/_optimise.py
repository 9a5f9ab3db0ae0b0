"""Population-based optimisers of the 2023 paper (GA, Algorithm 1; PSO, Algorithm 2, eqs 10-12)
and scipy's differential evolution, all evaluating a whole population per engine call."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from ._objective import Bounds, TuningError

FloatArray = NDArray[np.float64]
Objective = Callable[[FloatArray], FloatArray]

__all__ = ["GAOptions", "OptimResult", "PSOOptions", "differential_evolution", "ga", "pso"]

# Search sizes: the papers use 30-40 candidates and 150-400 iterations.  The caps keep a
# typing error (--population 1e8) from running for days or exhausting memory; a real search
# within them still has 25x the papers' budget.
MAX_POPULATION = 10_000
"""Largest GA population / PSO swarm / DE population (DE: popsize x genes)."""
MAX_ITERATIONS = 100_000
"""Largest number of GA generations / PSO or DE iterations."""
MAX_EVALUATIONS = 1_000_000
"""Largest planned number of objective evaluations (population x (iterations + 1))."""


@dataclass(frozen=True)
class OptimResult:
    """Outcome of a population-based search.

    Attributes
    ----------
    x : ndarray (d,)
        Best gain vector found.
    fun : float
        Its objective value.
    history : ndarray (iterations + 1,)
        Best objective after the initial population and after every generation/iteration.
    evaluations : int
        Objective evaluations (candidates) used.
    wall_time_s : float
        Elapsed time of the search.
    method : str
    options : dict
        Settings used, for the report.
    """

    x: FloatArray
    fun: float
    history: FloatArray
    evaluations: int
    wall_time_s: float
    method: str
    options: dict[str, Any] = field(default_factory=dict)


def _check_count(name: str, value: int, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TuningError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise TuningError(f"{name} must be at least {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise TuningError(f"{name} must be at most {maximum:,}, got {value:,}")
    return int(value)


def _check_budget(population: int, iterations: int) -> None:
    planned = population * (iterations + 1)
    if planned > MAX_EVALUATIONS:
        raise TuningError(
            f"population {population:,} x {iterations:,} iterations plans {planned:,} "
            f"evaluations; at most {MAX_EVALUATIONS:,}"
        )


def _evaluate(f: Objective, x: FloatArray) -> FloatArray:
    v = np.asarray(f(x), dtype=float)
    if v.shape != (x.shape[0],):
        raise TuningError(f"objective returned shape {v.shape} for {x.shape[0]} candidates")
    if not np.all(np.isfinite(v)):
        raise TuningError("objective returned NaN/inf; it must give a finite penalty instead")
    return v


@dataclass(frozen=True)
class GAOptions:
    """Genetic algorithm settings (defaults: the 2023 paper's, Algorithm 1).

    Parameters
    ----------
    population : int
        Genes per generation (40).
    generations : int
        Generations after the initial population (400).
    elite_fraction : float
        Share of the best genes copied unchanged to the next generation (5 %).
    crossover_rate : float
        Probability that a child is a blend of two parents rather than a copy of one (0.8).
    blend : float
        BLX-alpha extension: children of ``p1, p2`` lie on the segment extended by this
        fraction on each side (0.3), so the search can leave the parents' hull.
    mutation_rate : float
        Probability that each gene of a child is perturbed (0.2).
    mutation_scale : float
        Standard deviation of the perturbation as a fraction of the gene's range (0.1).
    tournament : int
        Tournament size of parent selection (3).
    """

    population: int = 40
    generations: int = 400
    elite_fraction: float = 0.05
    crossover_rate: float = 0.8
    blend: float = 0.3
    mutation_rate: float = 0.2
    mutation_scale: float = 0.1
    tournament: int = 3

    def __post_init__(self) -> None:
        _check_count("population", self.population, 2, MAX_POPULATION)
        _check_count("generations", self.generations, 1, MAX_ITERATIONS)
        _check_budget(self.population, self.generations)
        _check_count("tournament", self.tournament, 1)
        for name in ("elite_fraction", "crossover_rate", "mutation_rate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise TuningError(f"{name} must be in [0, 1], got {v}")
        if not (self.blend >= 0.0 and self.mutation_scale >= 0.0):
            raise TuningError("blend and mutation_scale must be >= 0")

    @property
    def n_elite(self) -> int:
        """Elite genes per generation (at least one, so the best is never lost)."""
        return max(1, round(self.elite_fraction * self.population))


def ga(
    f: Objective,
    bounds: Bounds,
    rng: np.random.Generator,
    options: GAOptions | None = None,
) -> OptimResult:
    """Genetic algorithm of 2023 Algorithm 1 (real-coded).

    Random initial population, then per generation: sort by objective, keep the elite
    unchanged, fill the rest with children from tournament-selected parents by BLX-alpha
    crossover and Gaussian mutation, clip to the bounds, evaluate the new generation in one
    call of ``f``.

    Parameters
    ----------
    f : callable
        Population (n, d) -> objective (n,), finite.
    bounds : Bounds
    rng : numpy.random.Generator
        The only source of randomness: the same seed gives the same result.
    options : GAOptions, optional

    Returns
    -------
    OptimResult
    """
    o = options or GAOptions()
    t0 = time.perf_counter()
    pop = bounds.sample(rng, o.population)
    fit = _evaluate(f, pop)
    evals = o.population
    history = [float(fit.min())]
    n_child = o.population - o.n_elite
    span = bounds.span
    for _ in range(o.generations):
        order = np.argsort(fit, kind="stable")
        pop, fit = pop[order], fit[order]
        # Tournament selection: the best of `tournament` random genes, for both parents.
        picks = rng.integers(0, o.population, size=(2, n_child, o.tournament))
        parents = pop[picks.min(axis=-1)]  # sorted population: smallest index = fittest
        a = rng.uniform(-o.blend, 1.0 + o.blend, size=(n_child, bounds.dim))
        blended = a * parents[0] + (1.0 - a) * parents[1]
        cross = rng.random(n_child) < o.crossover_rate
        children = np.where(cross[:, None], blended, parents[0])
        mutate = rng.random((n_child, bounds.dim)) < o.mutation_rate
        children = children + mutate * rng.normal(0.0, o.mutation_scale, children.shape) * span
        children = bounds.clip(children)
        child_fit = _evaluate(f, children)
        evals += n_child
        pop = np.concatenate([pop[: o.n_elite], children])
        fit = np.concatenate([fit[: o.n_elite], child_fit])
        history.append(float(fit.min()))
    best = int(np.argmin(fit))
    return OptimResult(
        x=pop[best].copy(),
        fun=float(fit[best]),
        history=np.array(history),
        evaluations=evals,
        wall_time_s=time.perf_counter() - t0,
        method="ga",
        options=dict(o.__dict__),
    )


@dataclass(frozen=True)
class PSOOptions:
    """Particle swarm settings (defaults: the 2023 paper's, Algorithm 2 and eqs 10-12).

    Parameters
    ----------
    particles : int
        Swarm size (30).
    iterations : int
        Iterations after the initial swarm (150).
    inertia : float
        Initial inertia weight ``omega_0`` (1.0).
    inertia_damping : float
        ``omega_d`` of eq 12, ``omega_i = omega_d omega_{i-1}`` (0.99).
    c1, c2 : float
        Cognitive and social coefficients (1.5, 2.0).
    max_velocity : float
        Velocity clamp as a fraction of each gene's range (0.2).

    Notes
    -----
    Eq 11 prints the social term as ``- C2 zeta2 (g_best - x)``, which would push particles
    away from the swarm's best; the standard attraction ``+ C2 zeta2 (g_best - x)`` is used.
    The paper does not print omega_0, omega_d, C1, C2: the defaults are the usual values of
    the damped-inertia PSO that eq 12 describes.
    """

    particles: int = 30
    iterations: int = 150
    inertia: float = 1.0
    inertia_damping: float = 0.99
    c1: float = 1.5
    c2: float = 2.0
    max_velocity: float = 0.2

    def __post_init__(self) -> None:
        _check_count("particles", self.particles, 2, MAX_POPULATION)
        _check_count("iterations", self.iterations, 1, MAX_ITERATIONS)
        _check_budget(self.particles, self.iterations)
        for name in ("inertia", "inertia_damping", "c1", "c2", "max_velocity"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0.0):
                raise TuningError(f"{name} must be a finite number >= 0, got {v}")


def pso(
    f: Objective,
    bounds: Bounds,
    rng: np.random.Generator,
    options: PSOOptions | None = None,
) -> OptimResult:
    """Particle swarm optimisation of 2023 Algorithm 2.

    ``v_i = omega_i v_{i-1} + C1 zeta1 (p_best - x) + C2 zeta2 (g_best - x)`` (eq 11 with the
    social sign corrected), ``x_i = x_{i-1} + v_i`` (eq 10), ``omega_i = omega_d omega_{i-1}``
    (eq 12); positions are clipped to the bounds (and the velocity component that hit a bound
    is zeroed), velocities clamped to ``max_velocity`` times the range.  The whole swarm is
    evaluated in one call of ``f`` per iteration.

    Returns
    -------
    OptimResult
    """
    o = options or PSOOptions()
    t0 = time.perf_counter()
    vmax = o.max_velocity * bounds.span
    x = bounds.sample(rng, o.particles)
    v = np.zeros_like(x)
    fx = _evaluate(f, x)
    evals = o.particles
    pbest, pbest_f = x.copy(), fx.copy()
    g = int(np.argmin(pbest_f))
    gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
    history = [gbest_f]
    w = o.inertia
    for _ in range(o.iterations):
        z1 = rng.random(x.shape)
        z2 = rng.random(x.shape)
        v = w * v + o.c1 * z1 * (pbest - x) + o.c2 * z2 * (gbest - x)
        v = np.clip(v, -vmax, vmax)
        x_new = x + v
        x = bounds.clip(x_new)
        v = np.where(x != x_new, 0.0, v)
        fx = _evaluate(f, x)
        evals += o.particles
        better = fx < pbest_f
        pbest[better] = x[better]
        pbest_f[better] = fx[better]
        g = int(np.argmin(pbest_f))
        if pbest_f[g] < gbest_f:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
        history.append(gbest_f)
        w *= o.inertia_damping
    return OptimResult(
        x=gbest,
        fun=gbest_f,
        history=np.array(history),
        evaluations=evals,
        wall_time_s=time.perf_counter() - t0,
        method="pso",
        options=dict(o.__dict__),
    )


def differential_evolution(
    f: Objective,
    bounds: Bounds,
    rng: np.random.Generator,
    *,
    popsize: int = 15,
    maxiter: int = 200,
    tol: float = 1e-8,
    polish: bool = True,
) -> OptimResult:
    """scipy's differential evolution on the same objective and bounds (third method, and
    the independent reference the GA and PSO are tested against).

    The population is evaluated in one call per generation (``vectorized=True``); the final
    L-BFGS-B polish, when on, evaluates single points.
    """
    _check_count("popsize", popsize, 1)
    _check_count("maxiter", maxiter, 1, MAX_ITERATIONS)
    # scipy's population is popsize x genes.
    _check_count("popsize x genes", popsize * bounds.dim, 1, MAX_POPULATION)
    _check_budget(popsize * bounds.dim, maxiter)
    t0 = time.perf_counter()
    history: list[float] = []
    count = [0]

    def batched(xt: FloatArray) -> FloatArray:
        x = np.atleast_2d(xt.T) if xt.ndim == 2 else xt[None, :]
        count[0] += x.shape[0]
        return _evaluate(f, x)

    def scalar(x: FloatArray) -> float:
        count[0] += 1
        return float(_evaluate(f, x[None, :])[0])

    def callback(intermediate_result: scipy.optimize.OptimizeResult) -> None:
        history.append(float(intermediate_result.fun))

    fixed = bounds.lower == bounds.upper
    if np.any(fixed):
        raise TuningError("differential evolution needs lo < hi for every gain")
    res = scipy.optimize.differential_evolution(
        batched,
        list(zip(bounds.lower, bounds.upper, strict=True)),
        popsize=popsize,
        maxiter=maxiter,
        tol=tol,
        rng=rng,
        vectorized=True,
        updating="deferred",
        polish=False,
        callback=callback,
    )
    x, fun = np.asarray(res.x, dtype=float), float(res.fun)
    if polish:
        pol = scipy.optimize.minimize(
            scalar, x, method="L-BFGS-B", bounds=list(zip(bounds.lower, bounds.upper, strict=True))
        )
        if pol.fun < fun:
            x, fun = np.asarray(pol.x, dtype=float), float(pol.fun)
        history.append(fun)
    return OptimResult(
        x=x,
        fun=fun,
        history=np.array(history if history else [fun]),
        evaluations=count[0],
        wall_time_s=time.perf_counter() - t0,
        method="de",
        options={"popsize": popsize, "maxiter": maxiter, "tol": tol, "polish": polish},
    )
