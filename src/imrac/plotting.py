"""Figures (matplotlib, imported only here and only when a plot is asked for)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ._outputs import atomic_output

if TYPE_CHECKING:  # pragma: no cover
    from .experiments import DesignResult, GaitResult
    from .sim import StepResponse
    from .tuning import TuningResult

__all__ = [
    "campaign_figures",
    "close_figure",
    "design_figure",
    "gait_figures",
    "gait_tracking_figure",
    "identification_figure",
    "new_figure",
    "plot_history",
    "plot_step",
    "save_figure",
    "step_figure",
    "tuning_figure",
]


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError("plotting needs matplotlib: pip install 'imrac[plot]'") from exc
    return plt


def new_figure(
    nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] | None = None
) -> Any:
    """A new figure with an ``nrows`` x ``ncols`` grid of axes: ``(fig, axes)``, axes 2-D."""
    plt = _pyplot()
    size = figsize if figsize is not None else (6.5 * ncols, 4.0 * nrows)
    return plt.subplots(nrows, ncols, figsize=size, squeeze=False)


def plot_step(
    response: StepResponse,
    ax: Any = None,
    *,
    labels: Sequence[str] | None = None,
    reference: bool = True,
) -> Any:
    """Draw every response of a :class:`~imrac.sim.StepResponse` on one axis (angle in rad)."""
    plt = _pyplot()
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    names = list(labels) if labels is not None else list(response.labels)
    for i in range(response.size):
        name = names[i] if i < len(names) and names[i] else f"response {i}"
        y = response.outputs[i]
        if not response.stable[i]:
            name += " (unstable)"
            # A diverging loop overflows; draw it until it leaves a sane range instead of
            # handing inf to the axis scaling.
            y = np.where(np.isfinite(y) & (np.abs(y) < 1e6), y, np.nan)
        ax.plot(response.time, y, label=name)
    if reference:
        ax.axhline(1.0, color="0.5", lw=0.8, ls="--", label="reference")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("joint angle [rad]")
    ax.set_title(f"Unit-step response ({response.view} loop)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return ax


def step_figure(
    panels: Sequence[tuple[str, StepResponse, Sequence[str]]],
) -> Any:
    """One figure with a panel per ``(title, response, labels)``."""
    plt = _pyplot()
    ncols = min(2, len(panels))
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.5 * ncols, 4 * nrows), squeeze=False)
    flat = axes.ravel()
    for ax, (title, resp, labels) in zip(flat, panels, strict=False):
        plot_step(resp, ax, labels=labels)
        ax.set_title(title)
    for ax in flat[len(panels) :]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def plot_history(ax: Any, history: Any, label: str) -> Any:
    """Best objective per iteration on a log axis (the papers' Figs 2 and 4)."""
    h = np.asarray(history, dtype=float)
    ax.semilogy(np.arange(h.size), h, label=label)
    ax.set_xlabel("iteration")
    ax.set_ylabel("best objective")
    ax.grid(True, which="both", alpha=0.3)
    return ax


def tuning_figure(result: TuningResult, response: StepResponse) -> Any:
    """Convergence history and the step response of the tuned gains, side by side."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4))
    plot_history(a1, result.history, result.method.upper())
    a1.set_title(f"{result.method.upper()} convergence ({result.criterion.upper()})")
    gains = ", ".join(f"{k}={v:.4g}" for k, v in result.gains.items())
    plot_step(response, a2, labels=[f"{result.controller.upper()} {gains}"])
    fig.tight_layout()
    return fig


def design_figure(result: DesignResult, walk: GaitResult) -> Any:
    """``imrac design --plot``: the search's convergence, the adaptation-rate grid, and the
    designed IMRAC walking (hip and knee, desired vs measured)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 7))
    plot_history(axes[0, 0], result.history, result.spec.provenance.get("method", "").upper())
    axes[0, 0].set_title("search convergence (all rounds)")
    grid = result.figures["rates"]["grid"]
    cs = [max(r["c"], 1e-3) for r in grid]
    axes[0, 1].semilogx(cs, [r["worst_error_ratio"] for r in grid], "o-")
    axes[0, 1].axvline(max(result.figures["rates"]["chosen_c"], 1e-3), color="k", ls="--",
                       label="chosen")  # fmt: skip
    axes[0, 1].set_xlabel("rate scale c (c = 0 plotted at 1e-3)")
    axes[0, 1].set_ylabel("worst-case RMS(e) / RMS(r)")
    axes[0, 1].set_title("adaptation rates, long walk, nominal + perturbed legs")
    axes[0, 1].legend()
    ref = walk.reference
    for i, (ax, j) in enumerate(zip(axes[1], ("hip", "knee"), strict=True)):
        ax.plot(ref.time, ref.angles_rad[:, i], "k--", lw=1.0, label="desired")
        for name, rec in walk.records.items():
            ax.plot(rec.time, rec.angle[:, 0, i], lw=1.0, label=name.upper())
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"{j} [rad]")
        ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def save_figure(fig: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``fig`` as PNG atomically (:func:`imrac._outputs.atomic_output`: never a
    half-written file); the figure is closed either way."""
    target = Path(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(target) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
    finally:
        _pyplot().close(fig)
    return target


def gait_figures(result: GaitResult) -> dict[str, Any]:
    """Figures in the style of 2023 Figs 8-11 / 2019 Figs 10-12, one per quantity.

    ``trajectories`` (desired vs actual angle), ``errors``, ``voltages`` and ``gains``
    (adaptive controllers only), each with a hip and a knee panel.
    """
    plt = _pyplot()
    ref = result.reference
    joints = ("hip", "knee")
    figs: dict[str, Any] = {}

    def joint_panels(title: str, unit: str, signal: str, lw: float, desired: bool) -> Any:
        fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True, squeeze=False)
        fig.suptitle(title)
        for i, (ax, j) in enumerate(zip(axes[:, 0], joints, strict=True)):
            if desired:
                ax.plot(ref.time, ref.angles_rad[:, i], "k--", lw=1.0, label="desired")
            for name, rec in result.records.items():
                ax.plot(rec.time, getattr(rec, signal)[:, 0, i], lw=lw, label=name.upper())
            ax.set_ylabel(f"{j} [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[0, 0].legend(loc="upper right", fontsize="small", ncol=3)
        axes[-1, 0].set_xlabel("time [s]")
        return fig

    figs["trajectories"] = joint_panels("Angular trajectories", "rad", "angle", 0.9, True)
    figs["errors"] = joint_panels("Tracking error (desired − actual)", "rad", "error", 0.8, False)
    figs["voltages"] = joint_panels("Motor voltage", "V", "voltage", 0.6, False)

    adaptive = {n: r for n, r in result.records.items() if r.signals}
    if adaptive:
        names = sorted({g for r in adaptive.values() for g in r.signals if g != "theta_m"})
        fig, axes = plt.subplots(
            len(names), 2, figsize=(12, 2.6 * len(names)), sharex=True, squeeze=False
        )
        fig.suptitle("Controller gains")
        for row, g in enumerate(names):
            for col, j in enumerate(joints):
                ax = axes[row, col]
                for name, rec in adaptive.items():
                    if g in rec.signals:
                        ax.plot(rec.time, rec.signals[g][:, 0, col], lw=0.9, label=name.upper())
                ax.set_title(f"{g} ({j})", fontsize="small")
                ax.grid(True, alpha=0.3)
        axes[0, 0].legend(fontsize="small")
        for col in range(2):
            axes[-1, col].set_xlabel("time [s]")
        fig.tight_layout()
        figs["gains"] = fig
    return figs


def gait_tracking_figure(result: GaitResult) -> Any:
    """Angles (top) and tracking errors (bottom), hip and knee side by side (2019 Fig 11)."""
    plt = _pyplot()
    ref = result.reference
    fig, axes = plt.subplots(2, 2, figsize=(13, 6.5), sharex=True, squeeze=False)
    fig.suptitle("Angular trajectories and tracking errors")
    for col, j in enumerate(("hip", "knee")):
        top, bottom = axes[0, col], axes[1, col]
        top.plot(ref.time, ref.angles_rad[:, col], "k--", lw=1.0, label="desired")
        for name, rec in result.records.items():
            top.plot(rec.time, rec.angle[:, 0, col], lw=0.9, label=name.upper())
            bottom.plot(rec.time, rec.error[:, 0, col], lw=0.8, label=name.upper())
        top.set_title(f"{j}", fontsize="small")
        top.set_ylabel(f"{j} [rad]")
        bottom.set_ylabel(f"{j} error [rad]")
        bottom.set_xlabel("time [s]")
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize="small", ncol=3)
    fig.tight_layout()
    return fig


def close_figure(fig: Any) -> None:
    """Release a figure that will not be saved."""
    _pyplot().close(fig)


def identification_figure(result: Any) -> Any:
    """Measured vs simulated angle (the 2019 paper's Fig 3), the voltage, and the residual
    autocorrelation with its 99 % bound."""
    plt = _pyplot()
    fig, (a1, a2, a3) = plt.subplots(
        3, 1, figsize=(8, 8), gridspec_kw={"height_ratios": [3, 1.2, 1.2]}
    )
    t = result.time
    split = t[result.n_estimation] if result.n_estimation < t.size else None
    a1.plot(t, np.degrees(result.measured), lw=1.0, label="measured")
    a1.plot(t, np.degrees(result.simulated), lw=1.0, ls="--", label="model")
    if split is not None:
        for ax in (a1, a2):
            ax.axvline(split, color="0.4", lw=0.8, ls=":")
        a1.text(split, a1.get_ylim()[1], " validation", va="top", fontsize="small")
    a1.set_ylabel("angle [deg]")
    coef = ", ".join(f"{x:.4g}" for x in result.a)
    a1.set_title(
        f"{result.method.upper()}: b = {result.b:.4g}, a = [{coef}]; fit {result.fit_pct:.1f} %"
    )
    a1.legend(loc="best", fontsize="small")
    a2.plot(t, result.voltage, lw=0.8, color="C2")
    a2.set_ylabel("voltage [V]")
    a2.set_xlabel("time [s]")
    r = result.residuals
    a3.stem(r.lags[1:], r.autocorr[1:], basefmt=" ")
    a3.axhline(r.bound, color="C3", lw=0.8, ls="--")
    a3.axhline(-r.bound, color="C3", lw=0.8, ls="--")
    a3.set_xlabel("lag [samples]")
    a3.set_ylabel("residual autocorr.")
    for ax in (a1, a2, a3):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return fig


def campaign_figures(result: Any) -> dict[str, Any]:
    """``rms_hist`` (RMS distribution per controller and joint) and ``rms_box`` (box plots)."""
    plt = _pyplot()
    joints = ("hip", "knee")
    ctrls = list(result.spec.controllers)
    figs: dict[str, Any] = {}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, j in zip(axes, joints, strict=True):
        for c in ctrls:
            v = result.table.get(f"{c}_{j}_rms")
            if v is None:
                continue
            v = np.asarray(v)[np.isfinite(v)]
            if v.size:
                ax.hist(np.degrees(v), bins=40, alpha=0.5, label=c)
        ax.set_xlabel(f"{j} tracking RMS [deg]")
        ax.set_ylabel("plants")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    fig.suptitle(f"{result.summary['n_plants']} perturbed plants (±{result.spec.perturb:g})")
    fig.tight_layout()
    figs["rms_hist"] = fig
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, j in zip(axes, joints, strict=True):
        data = []
        for c in ctrls:
            v = np.asarray(result.table.get(f"{c}_{j}_rms", np.zeros(0)))
            data.append(np.degrees(v[np.isfinite(v)]))
        ax.boxplot(data, tick_labels=ctrls, showfliers=True)
        ax.set_ylabel(f"{j} tracking RMS [deg]")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    figs["rms_box"] = fig
    return figs
