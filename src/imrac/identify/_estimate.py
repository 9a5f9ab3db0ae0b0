"""Estimating ``b / a(s)`` from a voltage/angle record.

``oe`` (default): a simplified refined instrumental-variable estimate (SRIVC: continuous-time
equation error on prefiltered derivatives, the prefilter and the instruments taken from the
current model) as the start, refined by output-error least squares — the simulated angle
(exact zero-order-hold simulation of the held voltage) against the measured one, over the
stable models only (:mod:`imrac.identify._model`).

``arx``: discrete-time equation error (least squares), converted to continuous time exactly
(the matrix logarithm inverts the zero-order hold); no refinement.  Consistent on noise-free
data, biased by noise.

``ga`` / ``pso`` / ``de``: the population searches of :mod:`imrac.tuning` on the output error
over a box of stable models around the SRIVC start (the 2023 authors identified their models
with a GA), each generation one batched simulation, then the same least-squares polish.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal
from numpy.typing import NDArray

from ..metrics._json import json_value
from ..plants._joint import JointModel
from ..sim._open_loop import simulate_open_loop
from ..tuning._objective import Bounds
from ..tuning._optimise import GAOptions, PSOOptions, differential_evolution, ga, pso
from ._data import IdentificationData, IdentificationError
from ._model import ModelStructure, coefficients, from_monic, to_params

FloatArray = NDArray[np.float64]

__all__ = [
    "IDENTIFY_METHODS",
    "IdentificationResult",
    "ResidualAnalysis",
    "fit_percent",
    "identify",
]

IDENTIFY_METHODS: tuple[str, ...] = ("oe", "arx", "ga", "pso", "de")
MAX_LAG = 25


def fit_percent(measured: FloatArray, simulated: FloatArray) -> float:
    """Normalised-RMSE fit, MATLAB ``compare``'s definition: ``100 (1 - |y - ŷ| / |y - ȳ|)``.

    Examples
    --------
    >>> fit_percent(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 2.0]))
    100.0
    """
    y = np.asarray(measured, dtype=float)
    e = np.linalg.norm(y - np.asarray(simulated, dtype=float))
    d = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - e / d)) if d > 0 else float("nan")


@dataclass(frozen=True)
class ResidualAnalysis:
    """Residual tests (MATLAB ``resid``): whiteness and independence from the input.

    ``autocorr[τ]`` (τ = 0..25) is the normalised autocorrelation of the residual, ``xcorr[τ]``
    (τ = −25..25) its normalised cross-correlation with the input; ``bound`` is the 99 %
    confidence bound ``2.58 / √N`` for a white residual independent of the input.
    """

    lags: FloatArray
    autocorr: FloatArray
    xcorr_lags: FloatArray
    xcorr: FloatArray
    bound: float

    @property
    def whiteness_share_outside(self) -> float:
        """Share of lags 1..25 whose autocorrelation leaves the bound."""
        return float(np.mean(np.abs(self.autocorr[1:]) > self.bound))

    @property
    def xcorr_share_outside(self) -> float:
        """Share of lags whose cross-correlation with the input leaves the bound."""
        return float(np.mean(np.abs(self.xcorr) > self.bound))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        out: dict[str, Any] = json_value(
            {
                "bound": self.bound,
                "autocorr": self.autocorr,
                "xcorr": self.xcorr,
                "whiteness_share_outside": self.whiteness_share_outside,
                "xcorr_share_outside": self.xcorr_share_outside,
                "white": self.whiteness_share_outside <= 0.05,
                "independent_of_input": self.xcorr_share_outside <= 0.05,
            }
        )
        return out


def residual_analysis(residual: FloatArray, u: FloatArray) -> ResidualAnalysis:
    """Auto- and cross-correlation of ``residual`` (with input ``u``) up to 25 lags."""
    e = np.asarray(residual, dtype=float) - np.mean(residual)
    v = np.asarray(u, dtype=float) - np.mean(u)
    n = e.size
    ree = np.array([np.dot(e[: n - k], e[k:]) for k in range(MAX_LAG + 1)])
    auto = ree / ree[0] if ree[0] > 0 else np.zeros_like(ree)
    scale = np.sqrt(np.dot(e, e) * np.dot(v, v))
    lags = np.arange(-MAX_LAG, MAX_LAG + 1)
    xc = np.array(
        [np.dot(e[k:], v[: n - k]) if k >= 0 else np.dot(e[: n + k], v[-k:]) for k in lags]
    )
    return ResidualAnalysis(
        np.arange(MAX_LAG + 1, dtype=float), auto, lags.astype(float),
        xc / scale if scale > 0 else np.zeros_like(xc), 2.58 / np.sqrt(n),
    )  # fmt: skip


@dataclass(frozen=True)
class IdentificationResult:
    """An identified model and the evidence for it.

    Attributes
    ----------
    b, a : float, ndarray
        ``b / (a[0] s^n + ... + a[n])``, highest power first, scaled per the structure.
    ci95_b, ci95_a : float, ndarray
        Half-widths of 95 % confidence intervals (output-error Jacobian at the estimate; they
        assume white residuals, so they are optimistic when the residual is coloured).
    fit_pct : float
        NRMSE fit on the validation part (on the estimation part when nothing was held back).
    fit_estimation_pct : float
    stable : bool
    time, measured, simulated : ndarray
        The whole record (angle relative to its first sample) and the model's simulation.
    n_estimation : int
        Samples used for estimation (the rest is validation).
    """

    structure: ModelStructure
    method: str
    b: float
    a: FloatArray
    ci95_b: float
    ci95_a: FloatArray
    fit_pct: float
    fit_estimation_pct: float
    fit_validation_pct: float | None
    stable: bool
    residuals: ResidualAnalysis
    time: FloatArray
    voltage: FloatArray
    measured: FloatArray
    simulated: FloatArray
    n_estimation: int
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def poles(self) -> FloatArray:
        """Model poles, rad/s (complex)."""
        return np.asarray(np.roots(self.a))

    def to_joint_model(self, name: str = "identified") -> JointModel:
        """The model as a plant usable wherever a preset is (third order only)."""
        if self.a.size != 4:
            raise IdentificationError(
                f"a joint model is third order; this one is order {self.a.size - 1}"
            )
        a1, a2, a3, a4 = (float(x) for x in self.a)
        return JointModel(self.b, a1, a2, a3, a4, name=name)

    def plot(self) -> Any:
        """Measured vs simulated angle, voltage and residual autocorrelation
        (:func:`imrac.plotting.identification_figure`; matplotlib imported only when called)."""
        from ..plotting import identification_figure

        return identification_figure(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready result (``imrac identify --json``)."""
        out: dict[str, Any] = json_value(
            {
                "b": self.b,
                "a": self.a,
                "order": self.structure.order,
                "fix_a1": self.structure.fix_a1,
                "method": self.method,
                "ci95": {"b": self.ci95_b, "a": self.ci95_a},
                "fit_pct": self.fit_pct,
                "fit_estimation_pct": self.fit_estimation_pct,
                "fit_validation_pct": self.fit_validation_pct,
                "stable": self.stable,
                "poles": [{"re": float(p.real), "im": float(p.imag)} for p in self.poles],
                "dc_gain": self.b / float(self.a[-1]) if self.a[-1] != 0 else None,
                "n_samples": int(self.time.size),
                "n_estimation": self.n_estimation,
                "dt_s": float(self.time[1] - self.time[0]),
                "residuals": self.residuals.to_dict(),
                **self.details,
            }
        )
        return out


# ---------------------------------------------------------------- building blocks


def _filtered(sig: FloatArray, den: FloatArray, order: int, dt: float) -> FloatArray:
    """``s^k / den(s) · sig`` for k = 0..order (rows), ``den`` monic of degree ``order``."""
    n = den.size - 1
    out = np.empty((order + 1, sig.size))
    for k in range(order + 1):
        num = np.zeros(n + 1)
        num[n - k] = 1.0
        if k == n:
            # s^n / den = 1 + (s^n - den) / den: the direct part, then a strictly proper rest.
            rem = num - den
            out[k] = sig + simulate_open_loop(rem[1:], den, sig, dt)[0]
        else:
            out[k] = simulate_open_loop(num[1:], den, sig, dt)[0]
    return out


def _stable_monic(den: FloatArray) -> FloatArray:
    roots = np.roots(den)
    roots = np.where(roots.real >= 0, -np.abs(roots.real) - 1e-6 + 1j * roots.imag, roots)
    return np.asarray(np.real(np.poly(roots)), dtype=np.float64)


def _srivc(
    u: FloatArray, y: FloatArray, order: int, dt: float, iterations: int = 30
) -> tuple[float, FloatArray, dict[str, Any]]:
    """Simplified refined IV for continuous-time OE models (Young): returns ``(b, monic)``."""
    best: tuple[float, float, FloatArray] | None = None
    # The first, least-squares step needs a prefilter (s + λ)^n; pick λ by the fit it gives.
    for lam in (0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0):
        if lam * dt > 0.5:
            break
        den_f = np.asarray(np.poly(-lam * np.ones(order)), dtype=np.float64)
        Y = _filtered(y, den_f, order, dt)
        U = _filtered(u, den_f, order, dt)[0]
        phi = np.column_stack([-Y[k] for k in range(order - 1, -1, -1)] + [U])
        theta, *_ = np.linalg.lstsq(phi, Y[order], rcond=None)
        monic = _stable_monic(np.concatenate([[1.0], theta[:order]]))
        yhat = simulate_open_loop([theta[order]], monic, u, dt)[0]
        f = fit_percent(y, yhat)
        if np.isfinite(f) and (best is None or f > best[0]):
            best = (f, float(theta[order]), monic)
    if best is None:
        raise IdentificationError("the equation-error start failed: the record is degenerate")
    _, b, monic = best
    done = 0
    for it in range(1, iterations + 1):
        done = it
        xhat = simulate_open_loop([b], monic, u, dt)[0]
        Y = _filtered(y, monic, order, dt)
        X = _filtered(xhat, monic, order, dt)
        U = _filtered(u, monic, order, dt)[0]
        phi = np.column_stack([-Y[k] for k in range(order - 1, -1, -1)] + [U])
        zeta = np.column_stack([-X[k] for k in range(order - 1, -1, -1)] + [U])
        try:
            theta = np.linalg.solve(zeta.T @ phi, zeta.T @ Y[order])
        except np.linalg.LinAlgError:
            break
        new = _stable_monic(np.concatenate([[1.0], theta[:order]]))
        change = np.max(np.abs(new - monic) / np.maximum(np.abs(monic), 1e-12))
        monic, b = new, float(theta[order])
        if change < 1e-10:
            break
    return b, monic, {"srivc_iterations": done}


def _arx(u: FloatArray, y: FloatArray, order: int, dt: float) -> tuple[float, FloatArray]:
    """Discrete ARX(n, n, 1) by least squares, then the exact inverse of the ZOH."""
    n = order
    T = y.size
    rows = np.column_stack(
        [-y[n - i : T - i] for i in range(1, n + 1)] + [u[n - i : T - i] for i in range(1, n + 1)]
    )
    theta, *_ = np.linalg.lstsq(rows, y[n:], rcond=None)
    den_z = np.concatenate([[1.0], theta[:n]])
    num_z = np.concatenate([[0.0], theta[n:]])
    with warnings.catch_warnings():
        # A leading zero in the numerator (one sample of delay) is expected here.
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        Ad, Bd, Cd, Dd = scipy.signal.tf2ss(num_z, den_z)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = Ad
    M[:n, n:] = Bd
    M[n, n] = 1.0
    L = scipy.linalg.logm(M) / dt
    if np.max(np.abs(np.imag(L))) > 1e-6 * max(1.0, float(np.max(np.abs(L)))):
        raise IdentificationError(
            "the ARX model has no continuous-time equivalent (a discrete pole on the negative "
            "real axis); use --method oe"
        )
    L = np.real(L)
    with warnings.catch_warnings():
        # The numerator's higher terms come out ~1e-12 (an all-pole plant has none): scipy
        # warns about them; only the constant term is kept.
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        num_c, den_c = scipy.signal.ss2tf(L[:n, :n], L[:n, n:], Cd, Dd)
    num_c = np.atleast_2d(num_c)[0]
    b, monic = from_monic(float(num_c[-1]), den_c)
    return b, monic


def _sim(params: FloatArray, order: int, u: FloatArray, dt: float) -> FloatArray:
    b, den = coefficients(params, order)
    return simulate_open_loop(b[:, None], den, u, dt)


def _param_bounds(order: int, dt: float) -> tuple[FloatArray, FloatArray]:
    """Log-coefficient bounds: no pole beyond the Nyquist frequency ``π / dt`` (the data
    cannot resolve one), none slower than 1e-6 rad/s; the gain within 1e-9..1e15."""
    wn = np.pi / dt
    hi: list[float] = []
    if order % 2 == 1:
        hi.append(np.log(wn))
    while len(hi) < order:
        hi += [np.log(2.0 * wn), np.log(wn * wn)]
    lo = [np.log(1e-6)] * order + [np.log(1e-9)]
    return np.asarray(lo), np.asarray([*hi, np.log(1e15)])


def _oe(
    p0: FloatArray, u: FloatArray, y: FloatArray, order: int, dt: float
) -> tuple[FloatArray, Any]:
    def residual(p: FloatArray) -> FloatArray:
        return np.asarray(_sim(p, order, u, dt)[0] - y)

    lo, hi = _param_bounds(order, dt)
    start = np.clip(p0, lo + 1e-9, hi - 1e-9)
    with np.errstate(over="ignore", invalid="ignore"):
        res = scipy.optimize.least_squares(
            residual, start, method="trf", x_scale="jac", ftol=1e-14, xtol=1e-14, gtol=1e-14,
            max_nfev=400, bounds=(lo, hi),
        )  # fmt: skip
    return np.asarray(res.x), res


def _population(
    method: str,
    p0: FloatArray,
    u: FloatArray,
    y: FloatArray,
    order: int,
    dt: float,
    rng: np.random.Generator,
    width: float,
) -> tuple[FloatArray, dict[str, Any]]:
    lo, hi = p0 - np.log(width), p0 + np.log(width)
    box = Bounds(lo, hi, tuple(f"p{i}" for i in range(p0.size)))
    scale = float(np.dot(y, y)) or 1.0

    def cost(P: FloatArray) -> FloatArray:
        with np.errstate(over="ignore", invalid="ignore"):
            e = _sim(np.asarray(P), order, u, dt) - y[None, :]
            c = np.sum(e * e, axis=1) / scale
        return np.where(np.isfinite(c), c, 1e6)

    if method == "ga":
        r = ga(cost, box, rng, GAOptions(population=40, generations=60))
    elif method == "pso":
        r = pso(cost, box, rng, PSOOptions(particles=40, iterations=60))
    else:
        r = differential_evolution(cost, box, rng)
    return np.asarray(r.x), {"population_cost": float(r.fun), "evaluations": int(r.evaluations)}


def identify(
    data: IdentificationData,
    structure: ModelStructure | None = None,
    *,
    method: str = "oe",
    validate: float = 0.3,
    rng: np.random.Generator | None = None,
    search_width: float = 10.0,
) -> IdentificationResult:
    """Identify ``b / a(s)`` from a record.

    Parameters
    ----------
    data : IdentificationData
        Voltage and angle, uniformly sampled; the joint is taken to start at rest (angles are
        taken relative to the first sample).
    structure : ModelStructure
        Order and the scale of the coefficients (default: third order, ``a1 = 0.001``).
    method : {"oe", "arx", "ga", "pso", "de"}
    validate : float
        Share of the record (at its end) held back for validation, ``[0, 1)``.
    rng : numpy.random.Generator, optional
        For ``ga`` / ``pso`` / ``de`` (default seed 0).
    search_width : float
        The population searches look within this factor of the start on every factor
        coefficient and the gain.

    Returns
    -------
    IdentificationResult

    Examples
    --------
    >>> t = np.arange(3000) * 1e-3
    >>> u = np.sign(np.sin(2 * np.pi * 0.7 * t))
    >>> y = simulate_open_loop([2.0], [1.0, 3.0, 2.0], u, 1e-3)[0]    # 2 / (s^2 + 3 s + 2)
    >>> r = identify(IdentificationData(t, u, y), ModelStructure(order=2, fix_a1=1.0))
    >>> [round(float(v), 6) for v in r.a], round(r.b, 6)
    ([1.0, 3.0, 2.0], 2.0)
    """
    st = structure or ModelStructure()
    if method not in IDENTIFY_METHODS:
        raise IdentificationError(
            f"unknown method {method!r}; known: {', '.join(IDENTIFY_METHODS)}"
        )
    est, _ = data.split(validate)
    n_est = est.n_samples
    dt = data.dt
    u_all = np.asarray(data.voltage_v, dtype=float)
    y_all = np.asarray(data.angle_rad, dtype=float) - float(data.angle_rad[0])
    u, y = u_all[:n_est], y_all[:n_est]
    order = st.order
    details: dict[str, Any] = {}
    if method == "arx":
        b_m, monic = _arx(u, y, order, dt)
        stable = bool(np.all(np.roots(monic).real < 0))
        p = to_params(b_m, monic) if stable else None
        res = None
    else:
        b0, m0, info = _srivc(u, y, order, dt)
        details.update(info)
        p0 = to_params(b0, m0)
        if method in ("ga", "pso", "de"):
            p0, info = _population(
                method, p0, u, y, order, dt, rng or np.random.default_rng(0), search_width
            )
            details.update(info)
        p, res = _oe(p0, u, y, order, dt)
        bb, den = coefficients(p, order)
        b_m, monic = float(bb[0]), den[0]
        stable = True
        details["oe_evaluations"] = int(res.nfev)
        _, hi = _param_bounds(order, dt)
        at_bound = bool(np.any(np.isclose(p[:order], hi[:order], rtol=0, atol=1e-6)))
        details["pole_at_nyquist_bound"] = at_bound
        if at_bound:
            details["note"] = (
                "a pole sits at the Nyquist bound pi/dt: the record does not resolve it (a "
                "lower order may describe the data as well)"
            )
    b_rep, a_rep = st.scale(b_m, monic)
    sim_all = simulate_open_loop([b_m], monic, u_all, dt)[0]
    if not np.all(np.isfinite(sim_all)):
        stable = False
    fit_est = fit_percent(y, sim_all[:n_est])
    fit_val = fit_percent(y_all[n_est:], sim_all[n_est:]) if n_est < data.n_samples else None
    # Confidence intervals: the output-error Jacobian at the estimate, mapped to coefficients.
    ci_b, ci_a = float("nan"), np.full(order + 1, np.nan)
    if p is not None and stable:
        J = res.jac if res is not None else _jacobian(p, u, y, order, dt)
        r = (sim_all[:n_est] - y) if res is None else res.fun
        dof = max(1, n_est - p.size)
        s2 = float(np.dot(r, r)) / dof
        try:
            cov_p = s2 * np.linalg.inv(J.T @ J)
        except np.linalg.LinAlgError:
            cov_p = None
        if cov_p is not None:
            G = _coefficient_jacobian(p, st)
            cov_c = G @ cov_p @ G.T
            half = 1.96 * np.sqrt(np.clip(np.diag(cov_c), 0.0, None))
            ci_b, ci_a = float(half[0]), half[1:]
    resid_part = slice(n_est, None) if fit_val is not None else slice(0, n_est)
    analysis = residual_analysis(y_all[resid_part] - sim_all[resid_part], u_all[resid_part])
    return IdentificationResult(
        structure=st, method=method, b=b_rep, a=a_rep, ci95_b=ci_b, ci95_a=ci_a,
        fit_pct=fit_val if fit_val is not None else fit_est, fit_estimation_pct=fit_est,
        fit_validation_pct=fit_val, stable=stable, residuals=analysis,
        time=np.asarray(data.t_s) - float(data.t_s[0]), voltage=u_all, measured=y_all,
        simulated=sim_all, n_estimation=n_est, details=details,
    )  # fmt: skip


def _jacobian(p: FloatArray, u: FloatArray, y: FloatArray, order: int, dt: float) -> FloatArray:
    h = 1e-6
    P = np.repeat(p[None, :], p.size + 1, axis=0)
    P[1:] += h * np.eye(p.size)
    Y = _sim(P, order, u, dt)
    return np.asarray(((Y[1:] - Y[0]) / h).T)


def _coefficient_jacobian(p: FloatArray, st: ModelStructure) -> FloatArray:
    def coef(q: FloatArray) -> FloatArray:
        b, den = coefficients(q, st.order)
        bs, a = st.scale(float(b[0]), den[0])
        return np.concatenate([[bs], a])

    c0 = coef(p)
    G = np.empty((c0.size, p.size))
    for i in range(p.size):
        h = 1e-7 * max(1.0, abs(p[i]))
        q = p.copy()
        q[i] += h
        G[:, i] = (coef(q) - c0) / h
    return G
