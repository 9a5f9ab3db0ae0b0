"""The walking experiments behind 2023 Table 6 and 2019 Table 3: running them, their
diagnostics (saturation, gains, 1 kHz loop radius), the ME/AE/RMS table and figures."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control import PD, PID
from ..experiments import GaitExperiment, GaitResult, Truth, run_gait_experiment
from ..plants import JointModel, as_plant_batch, preset_family
from ..sim import ZOHPlant, sampled_loop_radius
from ..trajectories import sine_reference
from ._report import Figure, Table, compare, fmt, gain_text
from ._settings import (
    CONTROLLER_LABEL,
    DESIGNED,
    DIFFERS,
    DT,
    JOINTS,
    NOT_IN_PAPER,
    RUN_2019,
    RUN_2023,
    SATURATION_FRACTION,
    SINE_2019,
    STAT_METRICS,
    TOL_EXPERIMENT,
    V_MAX,
)

__all__ = [
    "Experiment",
    "Stats",
    "diagnostics_table",
    "experiment_summary",
    "fmt_gains",
    "gain_change_text",
    "run_experiment",
    "stats_table",
    "walking_figures",
]


def _paper_names(res: GaitResult) -> GaitResult:
    """``imrac-paper`` renamed ``imrac`` (the papers' name) and the product's designed
    ``imrac`` renamed ``imrac-designed`` in every table of the result."""
    names = {"imrac": DESIGNED, "imrac-paper": "imrac"}

    def ren(d: dict[str, Any]) -> dict[str, Any]:
        return {names.get(k, k): v for k, v in d.items()}

    return dataclasses.replace(
        res, records=ren(res.records), stats=ren(res.stats), frozen=ren(res.frozen),
        initial_gains=ren(res.initial_gains),
        diverged=[names.get(c, c) for c in res.diverged],
    )  # fmt: skip


Stats = dict[str, dict[str, dict[str, float | None]]]


@dataclass
class Experiment:
    """One walking experiment: its result, run time and per-(controller, joint) diagnostics."""

    key: str
    paper: str
    truth: str
    label: str
    result: GaitResult
    wall_s: float
    diag: dict[str, dict[str, dict[str, Any]]]

    @property
    def stats(self) -> Stats:
        """``{controller: {joint: {me, ae, rms}}}``; None for a diverged joint."""
        out: Stats = {}
        for c, per in self.result.stats.items():
            out[c] = {}
            for j, s in per.items():
                ok = bool(s["stable"])
                out[c][j] = {m: (float(s[m]) if ok else None) for m in STAT_METRICS}
        return out


def _sampled_radius(
    plant: JointModel, kind: str, gain_sets: Sequence[Sequence[float]], delay: int
) -> list[float | None]:
    """max |z| of the linear 1 kHz loop (discrete PD/PID, 2 ms filter) for each gain set."""
    out: list[float | None] = [None] * len(gain_sets)
    ok = [i for i, g in enumerate(gain_sets) if all(math.isfinite(float(x)) for x in g)]
    if not ok:
        return out
    x = np.array([list(gain_sets[i]) for i in ok], dtype=float)
    zplant = ZOHPlant(as_plant_batch(plant).broadcast_to(len(ok)), DT)
    ctrl: PD | PID
    if kind == "pd":
        ctrl = PD(x[:, 0], x[:, 1], dt=DT, u_max=None)
    else:
        ctrl = PID(x[:, 0], x[:, 1], x[:, 2], dt=DT, u_max=None)
    radius = sampled_loop_radius(zplant, ctrl, delay_samples=delay)
    for i, r in zip(ok, radius, strict=True):
        out[i] = float(r)
    return out


def _diagnostics(res: GaitResult) -> dict[str, dict[str, dict[str, Any]]]:
    """Saturation, gain changes, sampled-loop radius and frozen-gain stability per joint."""
    cfg = res.config
    models = preset_family(cfg.family)
    delay = cfg.delay_samples if cfg.truth == "nonlinear" else 0
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for name, rec in res.records.items():
        out[name] = {}
        for i, joint in enumerate(JOINTS):
            v = rec.voltage[:, 0, i]
            with np.errstate(invalid="ignore"):
                sat = float(np.mean(np.abs(v) >= SATURATION_FRACTION * V_MAX))
            d: dict[str, Any] = {
                "saturated_share": sat,
                "max_abs_voltage_v": float(np.nanmax(np.abs(v))),
                "stable": bool(res.stats[name][joint]["stable"]),
            }
            init = res.initial_gains[name][joint]
            gains: dict[str, dict[str, Any]] = {}
            for g, g0 in init.items():
                if g not in rec.signals:
                    continue
                s = rec.signals[g][:, 0, i]
                finite = bool(np.all(np.isfinite(s)))
                change = float(np.max(np.abs(s - g0))) if finite else math.inf
                gains[g] = {
                    "initial": float(g0),
                    "final": float(s[-1]),
                    "min": float(np.min(s)) if finite else None,
                    "max": float(np.max(s)) if finite else None,
                    "max_abs_change": change,
                    "max_rel_change": change / abs(g0) if g0 != 0 else None,
                }
            d["gains"] = gains
            rels = [x["max_rel_change"] for x in gains.values() if x["max_rel_change"] is not None]
            d["max_rel_gain_change"] = max(rels) if rels else None
            kind = "pd" if list(init) == ["K", "Lambda"] else "pid"
            sets = [
                [float(v) for v in init.values()],
                [gains[g]["final"] if g in gains else init[g] for g in init],
            ]
            r0, r1 = _sampled_radius(models[joint], kind, sets, delay)
            d["sampled_delay_samples"] = delay
            d["sampled_max_abs_z_initial"] = r0
            d["sampled_max_abs_z_final"] = r1
            fa = res.frozen.get(name, {}).get(joint)
            if fa is not None:
                st = np.asarray(fa.stable, dtype=bool)
                bad = np.flatnonzero(~st)
                d["frozen"] = {
                    "instants": int(st.size),
                    "stable_share": float(np.mean(st)) if st.size else None,
                    "all_stable": bool(np.all(st)),
                    "first_unstable_s": float(fa.time[bad[0]]) if bad.size else None,
                    "lyapunov_pd_share": float(np.mean(fa.lyapunov_pd)) if st.size else None,
                }
            out[name][joint] = d
    return out


def run_experiment(paper: str, truth: Truth, duration_s: float, seed: int) -> Experiment:
    if paper == "2023":
        cfg = GaitExperiment(
            family="amiri2023",
            truth=truth,
            controllers=RUN_2023,
            duration_s=duration_s,
            dt=DT,
            seed=seed,
        )
    else:
        ref = sine_reference(
            tuple(SINE_2019["amplitude_rad"]),
            period_s=float(SINE_2019["period_s"]),
            offset_rad=tuple(SINE_2019["offset_rad"]),
            duration_s=duration_s,
            dt=DT,
        )
        cfg = GaitExperiment(
            family="amiri2019",
            truth=truth,
            controllers=RUN_2019,
            reference=ref,
            stride_s=float(SINE_2019["period_s"]),
            duration_s=duration_s,
            dt=DT,
            seed=seed,
        )
    t0 = time.perf_counter()
    res = _paper_names(run_gait_experiment(cfg))
    wall = time.perf_counter() - t0
    label = "virtual exoskeleton" if truth == "nonlinear" else "identified models alone"
    return Experiment(f"{paper}_{truth}", paper, truth, label, res, wall, _diagnostics(res))


def gain_change_text(d: Mapping[str, Any]) -> str:
    bits = []
    for g, x in d["gains"].items():
        rel = x["max_rel_change"]
        rel_t = f", max change {100 * rel:.3g} %" if rel is not None and math.isfinite(rel) else ""
        bits.append(f"{g} {fmt(x['initial'])} → {fmt(x['final'])}{rel_t}")
    return "; ".join(bits)


def _stat_reason(exp: Experiment, c: str, joint: str, paper: float, ours: float | None) -> str:
    d = exp.diag[c][joint]
    if ours is None:
        return f"diverged on the {exp.label}: {gain_change_text(d)}"
    sat = f"the voltage is saturated {100 * d['saturated_share']:.3g} % of the run"
    if d["saturated_share"] < 0.5:
        return (
            f"ours {ours / paper:.3g} × the paper ({sat}); the paper's reference trajectory, "
            "adaptation gains, sampling and hardware are not printed"
        )
    return f"{sat}: {_radius_text(d)}; gains {gain_change_text(d)}"


def _radius_text(d: Mapping[str, Any]) -> str:
    """What the 1 kHz loop radius of the initial and final gains says about saturation."""
    z0, z1 = d["sampled_max_abs_z_initial"], d["sampled_max_abs_z_final"]
    delay = d["sampled_delay_samples"]
    loop = f"linear 1 kHz loop (sensor delay {delay} sample{'' if delay == 1 else 's'})"
    if z0 is not None and z0 > 1.0:
        return (
            f"the initial gains' {loop} is unstable (max |z| = {fmt(z0)}), so the loop rings "
            "at ±12 V from the start"
        )
    if z1 is not None and z1 > 1.0:
        return (
            f"the initial gains' {loop} is stable (max |z| = {fmt(z0)}), but the adaptation "
            f"takes the gains to an unstable one (final max |z| = {fmt(z1)})"
        )
    return (
        f"the {loop} is stable with the initial and the final gains (max |z| = {fmt(z0)}, "
        f"{fmt(z1)}): the saturation comes from large errors times the gains, not from "
        "sampled-loop instability"
    )


def stats_table(
    key: str,
    title: str,
    source: str,
    exp: Experiment,
    printed: Mapping[str, Mapping[str, tuple[float, float, float]]],
    other: Experiment | None = None,
) -> Table:
    rows: list[dict[str, Any]] = []
    ours_all = exp.stats
    other_all = other.stats if other is not None else None
    reasons: list[str] = []
    for c in printed:
        for joint in JOINTS:
            d = exp.diag[c][joint]
            why = None
            for m_i, m in enumerate(STAT_METRICS):
                ours = ours_all[c][joint][m]
                row: dict[str, Any] = {
                    "controller": CONTROLLER_LABEL[c],
                    "joint": joint,
                    "metric": m.upper(),
                }
                row.update(compare(printed[c][joint][m_i], ours, TOL_EXPERIMENT))
                row["stable"] = d["stable"]
                row["saturated_share"] = d["saturated_share"]
                if other_all is not None:
                    row["ours_other_truth"] = other_all[c][joint][m]
                if row["verdict"] == DIFFERS:
                    row["reason"] = _stat_reason(exp, c, joint, printed[c][joint][m_i], ours)
                    why = why or row["reason"]
                rows.append(row)
            if why is not None:
                reasons.append(f"- {CONTROLLER_LABEL[c]} {joint}: {why}.")
    if DESIGNED in ours_all:
        # Not in the paper: the same walk with IMRAC designed by imrac for this loop.
        for joint in JOINTS:
            d = exp.diag[DESIGNED][joint]
            for m in STAT_METRICS:
                row = {"controller": CONTROLLER_LABEL[DESIGNED], "joint": joint,
                       "metric": m.upper(), "paper": None, "ours": ours_all[DESIGNED][joint][m],
                       "rel_diff": None, "verdict": NOT_IN_PAPER, "stable": d["stable"],
                       "saturated_share": d["saturated_share"]}  # fmt: skip
                if other_all is not None:
                    row["ours_other_truth"] = other_all[DESIGNED][joint][m]
                rows.append(row)
    columns = [
        ("controller", "controller"),
        ("joint", "joint"),
        ("metric", "metric"),
        ("paper", "paper (rad)"),
        ("ours", "ours (rad)"),
        ("rel_diff", "rel. diff"),
    ]
    if other is not None:
        columns.append(("ours_other_truth", f"ours, {other.label}"))
    columns += [("saturated_share", "saturated share"), ("verdict", "verdict")]
    wide = _wide_stats(printed, ours_all)
    notes = [
        f"Ours: {exp.result.config.duration_s:g} s at {DT * 1e3:g} ms on the {exp.label}; ME = "
        "max |e|, AE = mean |e|, RMS = sqrt(mean e²) over every sample of e = reference − "
        "angle (true angle, not the measurement). Saturated share: fraction of samples with "
        f"|V| ≥ {SATURATION_FRACTION:g} × {V_MAX:g} V. A diverged joint has no statistics "
        "('—', verdict differs).",
        wide,
    ]
    if reasons:
        notes.append("Why rows differ:\n\n" + "\n".join(reasons))
    return Table(key, title, source, TOL_EXPERIMENT, columns, rows, notes)


def _wide_stats(
    printed: Mapping[str, Mapping[str, tuple[float, float, float]]], ours: Stats
) -> str:
    """The paper's layout (controllers × joint statistics), cells 'ours (paper)'."""
    head = ["controller"] + [f"{j} {m.upper()}" for j in JOINTS for m in STAT_METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for c in printed:
        cells = [CONTROLLER_LABEL[c]]
        for j in JOINTS:
            for m_i, m in enumerate(STAT_METRICS):
                cells.append(f"{fmt(ours[c][j][m])} ({fmt(printed[c][j][m_i])})")
        lines.append("| " + " | ".join(cells) + " |")
    return "In the paper's layout, ours (paper):\n\n" + "\n".join(lines)


def diagnostics_table(exps: Sequence[Experiment]) -> Table:
    rows = []
    for exp in exps:
        for c, per in exp.diag.items():
            for joint, d in per.items():
                fr = d.get("frozen") or {}
                rows.append(
                    {
                        "experiment": f"{exp.paper}, {exp.label}",
                        "controller": CONTROLLER_LABEL.get(c, c),
                        "joint": joint,
                        "paper": None,
                        "ours": d["saturated_share"],
                        "rel_diff": None,
                        "max_abs_voltage_v": d["max_abs_voltage_v"],
                        "gains": gain_change_text(d),
                        "max_rel_gain_change": d["max_rel_gain_change"],
                        "sampled_max_abs_z_initial": d["sampled_max_abs_z_initial"],
                        "sampled_max_abs_z_final": d["sampled_max_abs_z_final"],
                        "frozen_stable_share": fr.get("stable_share"),
                        "frozen_first_unstable_s": fr.get("first_unstable_s"),
                        "frozen_lyapunov_pd_share": fr.get("lyapunov_pd_share"),
                        "diverged": not d["stable"],
                        "verdict": NOT_IN_PAPER,
                    }
                )
    return Table(
        "experiment_diagnostics",
        "Walking experiments: saturation, gains, 1 kHz loop radius and frozen-gain stability",
        "not in either paper: what explains our Table 6 / Table 3 numbers",
        None,
        [
            ("experiment", "experiment"),
            ("controller", "controller"),
            ("joint", "joint"),
            ("ours", "saturated share"),
            ("max_abs_voltage_v", "max |V| (V)"),
            ("gains", "gains: initial → final"),
            ("sampled_max_abs_z_initial", "max |z|, initial gains"),
            ("sampled_max_abs_z_final", "max |z|, final gains"),
            ("frozen_stable_share", "frozen-gain stable share"),
            ("frozen_first_unstable_s", "first unstable instant (s)"),
            ("diverged", "diverged"),
            ("verdict", "verdict"),
        ],
        rows,
        [
            "max |z|: largest pole magnitude of the linear 1 kHz sampled loop of the identified "
            "model with the gains frozen (ZOH, discrete PD/PID with 2 ms derivative filter, the "
            "run's sensor delay: 1 sample on the virtual exoskeleton, 0 on the identified "
            "models); above 1 the discrete loop is unstable and the saturated loop rings at "
            "±12 V. Frozen-gain stability: the *ideal continuous* loop with the gains of each "
            "1 s instant (`frozen_gain_analysis`, 2023 eq 37 Lyapunov test alongside); it "
            "does not see the sampling. Max change: max over the run of |g(t) − g(0)|/|g(0)|."
        ],
    )


def walking_figures(exp: Experiment, specs: Sequence[tuple[str, str, str]]) -> list[Figure]:
    """Figures of one experiment: ``(file, caption, which)``; ``which`` is a key of
    :func:`imrac.plotting.gait_figures` or ``"tracking"`` (trajectories and errors)."""
    cache: dict[str, Any] = {}

    def draw(which: str) -> Any:
        from ..plotting import gait_figures, gait_tracking_figure

        if which == "tracking":
            return gait_tracking_figure(exp.result)
        if not cache:
            cache.update(gait_figures(exp.result))
        fig = cache.pop(which)
        if not any(w in cache for _, _, w in specs):
            _close_figures(cache)
        return fig

    def painter(which: str) -> Callable[[], Any]:
        return lambda: draw(which)

    return [Figure(name, caption, painter(which)) for name, caption, which in specs]


def _close_figures(cache: dict[str, Any]) -> None:
    from ..plotting import close_figure

    for fig in cache.values():
        close_figure(fig)
    cache.clear()


def fmt_gains(initial: Mapping[str, Mapping[str, Mapping[str, float]]]) -> str:
    return "; ".join(
        f"{CONTROLLER_LABEL.get(c, c)} "
        + ", ".join(f"{j} ({gain_text(g)})" for j, g in per.items())
        for c, per in initial.items()
    )


def experiment_summary(exp: Experiment) -> dict[str, Any]:
    return {
        "wall_time_s": exp.wall_s,
        "label": exp.label,
        "result": exp.result.to_dict(),
        "diagnostics": exp.diag,
    }
