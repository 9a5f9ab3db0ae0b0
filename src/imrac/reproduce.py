"""Paper reproduction (``imrac reproduce``): the papers' tables recomputed, side by side.

An adapter: it runs the numerics (:mod:`imrac.plants`, :mod:`imrac.control`,
:mod:`imrac.sim`, :mod:`imrac.tuning`, :mod:`imrac.stability`) and writes ``report.md``,
``tables.json`` and PNG figures.  Nothing in the numerics imports it.

Every table row carries the paper's value (``paper``), ours (``ours``), the relative
difference ``(ours - paper) / |paper|`` (``rel_diff``) and a verdict:

* ``"agrees"`` — within the table's stated relative tolerance;
* ``"differs"`` — outside it;
* ``"cannot follow from the paper's equations"`` — the printed number is shown (with the
  computation, in the row's ``reason`` and in the report) to be impossible under the paper's
  own model and equations;
* ``"not printed in the paper"`` / ``"not in the paper"`` — no printed counterpart;
* ``"holds"`` / ``"does not hold"`` — a claim of a paper's text (table ``claims``),
  evaluated on the paper's printed numbers and on each of our walking experiments.

Reference values are the papers' printed numbers (cited by table) and nothing else; every
"ours" number is computed here, never typed in.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy
from numpy.typing import NDArray

from . import __version__
from ._outputs import OutputError, atomic_write_text
from ._outputs import check_output_dir as _check_output_dir
from .control import PD, PID, make_controller
from .errors import InputError
from .experiments import GaitExperiment, GaitResult, run_gait_experiment
from .experiments._gait import DEFAULT_RATES, Truth
from .metrics import trapezoid_weights
from .metrics._json import json_value
from .plants import ActuatorChain, JointModel, as_plant_batch, get_preset, preset_family
from .sim import StepResponse, ZOHPlant, sampled_loop_poles, step_response
from .stability import ultimate_gain
from .trajectories import sine_reference
from .tuning import PSOOptions, StepObjective, TuningResult, tune, zn_pid_gains
from .tuning._paper import PAPER_GAINS

FloatArray = NDArray[np.float64]
PAPERS: tuple[str, ...] = ("2019", "2023", "all")
JOINTS: tuple[str, ...] = ("hip", "knee")

__all__ = [
    "AGREES",
    "CANNOT",
    "DIFFERS",
    "EXPERIMENT_DURATION_S",
    "HOLDS",
    "NOT_HOLD",
    "PAPERS",
    "SATURATED_PSO",
    "ReproduceError",
    "check_output_dir",
    "reproduce",
]

# --- settings -------------------------------------------------------------------------------
T_END = 10.0  # s, ITAE horizon (issue default; the paper does not print it)
DT = 1e-3  # s
ZN_STEP = 0.01  # V/rad, Ks of Algorithm 1
FINE_T_END, FINE_DT = 0.5, 1e-5  # s: grid for rise times of a few milliseconds
TOL_GAIN = 0.01  # relative tolerance for gains and the ultimate point
TOL_METRIC = 0.05  # relative tolerance for step metrics, objective values, iteration counts
CONVERGED_REL = 1e-3  # "converged": best objective within 0.1 % of the final best
# Actuator-aware tuning: the saturated sampled loop costs ~0.3 s per population call (10,001
# sequential samples), so the paper's 30 x 150 swarm would take ~45 s per joint.  PSO only,
# with a larger swarm and fewer iterations; the report states it.
SATURATED_PSO = PSOOptions(particles=48, iterations=12)
V_MAX = 12.0

AGREES = "agrees"
DIFFERS = "differs"
CANNOT = "cannot follow from the paper's equations"
NOT_PRINTED = "not printed in the paper"
NOT_IN_PAPER = "not in the paper"

SRC_2019 = "Amiri, Ramli, Ibrahim, IEEE Access 7 (2019)"
SRC_2023 = "Amiri, Ramli, Barari, Mathematics 11 (2023) 1564"

# Numbers printed in the 2023 paper's text (not in PAPER_GAINS, which holds gains only).
# Final objective values: §3.2 (below Fig 2) and §3.3 (below Fig 4).
PAPER_2023_FINAL_OBJECTIVE: Mapping[tuple[str, str], float] = {
    ("hip", "ga"): 9.7e-6,
    ("knee", "ga"): 1.1e-4,
    ("hip", "pso"): 8.7e-8,
    ("knee", "pso"): 1.5e-5,
}
# Iterations to converge: "GA needs 166 iterations" (§3.2), "after 70 and 50 iterations" (§3.3).
PAPER_2023_CONVERGENCE_ITERATIONS: Mapping[tuple[str, str], int] = {
    ("hip", "ga"): 166,
    ("knee", "ga"): 166,
    ("hip", "pso"): 70,
    ("knee", "pso"): 50,
}
# Table 5: (AE in rad, rise time in s).
PAPER_2023_TABLE5: Mapping[tuple[str, str], tuple[float, float]] = {
    ("hip", "ga"): (0.0511, 1.2411),
    ("hip", "pso"): (0.0485, 1.1967),
    ("hip", "zn"): (0.0585, 1.3406),
    ("knee", "ga"): (0.0302, 1.1366),
    ("knee", "pso"): (0.03211, 1.1500),
    ("knee", "zn"): (0.04448, 1.1954),
}
METHOD_LABEL = {"ga": "GA", "pso": "PSO", "zn": "Z-N"}


class ReproduceError(InputError):
    """Settings that cannot be used (unknown paper, output path that is a file, bad seed)."""


# --- small helpers --------------------------------------------------------------------------
def rel_diff(paper: float | None, ours: float | None) -> float | None:
    """``(ours - paper) / |paper|``; None when either is missing or not finite, or paper is 0."""
    if paper is None or ours is None:
        return None
    if not (math.isfinite(paper) and math.isfinite(ours)) or paper == 0.0:
        return None
    return (ours - paper) / abs(paper)


def _compare(paper: float | None, ours: float | None, tol: float) -> dict[str, Any]:
    r = rel_diff(paper, ours)
    if paper is None:
        verdict = NOT_PRINTED
    elif r is None:
        verdict = DIFFERS
    else:
        verdict = AGREES if abs(r) <= tol else DIFFERS
    return {"paper": paper, "ours": ours, "rel_diff": r, "verdict": verdict}


def _printed(plant: str, tag: str) -> dict[str, float]:
    """Printed gains of ``plant`` whose source label contains ``(tag)``."""
    for _, source, gains in PAPER_GAINS[plant]:
        if f"({tag})" in source:
            return dict(gains)
    raise KeyError(f"no printed {tag} gains for {plant}")  # pragma: no cover


def _converged_at(history: FloatArray) -> int:
    """First iteration whose best objective is within :data:`CONVERGED_REL` of the final."""
    h = np.asarray(history, dtype=float)
    final = float(h[-1])
    return int(np.flatnonzero(h <= final + CONVERGED_REL * abs(final))[0])


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            return "—"
        if x == 0.0:
            return "0"
        a = abs(x)
        return f"{x:.3g}" if (a >= 1e5 or a < 1e-3) else f"{x:.5g}"
    if isinstance(v, list | tuple):
        return ", ".join(_fmt(x) for x in v) if v else "—"
    return str(v)


def _pct(v: Any) -> str:
    if v is None or not math.isfinite(float(v)):
        return "—"
    return f"{100.0 * float(v):+.3g} %"


@dataclass
class Table:
    """One reproduced table: rows with ``paper``, ``ours``, ``rel_diff``, ``verdict``."""

    key: str
    title: str
    source: str
    tolerance: float | None
    columns: list[tuple[str, str]]
    rows: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "title": self.title,
            "source": self.source,
            "tolerance_rel": self.tolerance,
            "columns": [k for k, _ in self.columns],
            "rows": self.rows,
            "notes": self.notes,
        }

    def markdown(self) -> str:
        """The table as GitHub markdown, with its source, tolerance and notes."""
        lines = [f"### {self.title}", "", f"Source: {self.source}."]
        if self.tolerance is not None:
            lines[-1] += f" Verdict tolerance: |rel. diff| ≤ {100 * self.tolerance:g} %."
        lines.append("")
        lines.append("| " + " | ".join(h.replace("|", "\\|") for _, h in self.columns) + " |")
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        for row in self.rows:
            cells = [
                _pct(row.get(k)) if k.startswith("rel_diff") else _fmt(row.get(k))
                for k, _ in self.columns
            ]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        for note in self.notes:
            lines.extend(["", note])
        return "\n".join(lines) + "\n"


@dataclass
class _Figure:
    """A figure to draw once every number is computed: file name, caption, painter."""

    name: str
    caption: str
    draw: Callable[[], Any]


@dataclass
class _Part:
    tables: list[Table] = field(default_factory=list)
    computations: dict[str, Any] = field(default_factory=dict)
    histories: dict[str, list[float]] = field(default_factory=dict)
    figures: list[_Figure] = field(default_factory=list)
    findings: list[str] = field(default_factory=list)
    settings: list[str] = field(default_factory=list)
    findings_heading: str | None = None  # None: "Where the paper's numbers cannot follow"


# --- 2019: Table 2 --------------------------------------------------------------------------
def _zn_consistency(kp: float, ki: float, kd: float) -> dict[str, Any]:
    """What eqs 30-32 say about one printed (Kp, Ki, Kd): each pair of equations fixes
    (Kcr, Tu) and predicts the third gain.  Any Z-N triple has Ki Kd / Kp^2 = 1/4."""
    kcr = kp / 0.6  # eq 30
    tu = 1.2 * kcr / ki  # eq 31
    kd_pred = 3.0 * kcr * tu / 40.0  # eq 32
    tu_32 = 40.0 * kd / (3.0 * kcr)  # eqs 30 + 32
    ki_pred = 1.2 * kcr / tu_32
    kcr_3132 = math.sqrt(ki * kd / 0.09)  # eqs 31 x 32: Ki Kd = 0.09 Kcr^2
    tu_3132 = 1.2 * kcr_3132 / ki
    kp_pred = 0.6 * kcr_3132
    return {
        "invariant": ki * kd / kp**2,
        "pairings": [
            ("eqs 30+31", kcr, tu, "Kd", kd, kd_pred),
            ("eqs 30+32", kcr, tu_32, "Ki", ki, ki_pred),
            ("eqs 31+32", kcr_3132, tu_3132, "Kp", kp, kp_pred),
        ],
    }


def _paper2019() -> _Part:
    part = _Part()
    gains_rows: list[dict[str, Any]] = []
    ult_rows: list[dict[str, Any]] = []
    cons_rows: list[dict[str, Any]] = []
    panels: list[tuple[str, StepResponse, list[str]]] = []
    comp: dict[str, Any] = {}
    for joint in JOINTS:
        name = f"amiri2019:{joint}"
        plant = get_preset(name)
        printed = _printed(name, "Z-N")
        res = tune(plant, "zn", controller="pid", t_end=T_END, dt=DT, zn_step=ZN_STEP)
        kcr_s, tu_s = float(res.extra["kcr"]), float(res.extra["tu_s"])
        ug = ultimate_gain(plant.num, plant.den)
        kcr_a, tu_a, wu = float(ug.gain), float(ug.period_s), float(ug.omega_rad_s)
        ours = {"search": res.gains, "analytic": zn_pid_gains(kcr_a, tu_a)}
        for g in ("Kp", "Ki", "Kd"):
            for how, label in (("search", "Algorithm 1 search"), ("analytic", "analytic Ku, Tu")):
                row: dict[str, Any] = {"joint": joint, "gain": g, "ours_from": label}
                row.update(_compare(printed[g], ours[how][g], TOL_GAIN))
                if row["verdict"] == DIFFERS:
                    row["reason"] = (
                        f"the plant's ultimate point is Ku = {kcr_a:.4g} V/rad, "
                        f"Tu = {tu_a:.4g} s (analytic); Table 2 implies "
                        f"Kcr = {printed['Kp'] / 0.6:.4g}, "
                        f"Tu = {1.2 * printed['Kp'] / 0.6 / printed['Ki']:.4g} s (eqs 30-31)"
                    )
                gains_rows.append(row)
        cons = _zn_consistency(printed["Kp"], printed["Ki"], printed["Kd"])
        for pair, kcr_i, tu_i, pred, val, val_pred in cons["pairings"]:
            row = {
                "joint": joint,
                "equations": pair,
                "kcr": kcr_i,
                "tu_s": tu_i,
                "predicts": pred,
                "invariant": cons["invariant"],
            }
            row.update(_compare(val, val_pred, TOL_GAIN))
            if row["verdict"] == DIFFERS:
                row["verdict"] = CANNOT
                row["reason"] = (
                    f"no single (Kcr, Tu) gives the printed {pred}: eqs 30-32 force "
                    f"Ki Kd / Kp^2 = 0.25, the printed gains give {cons['invariant']:.4f}"
                )
            cons_rows.append(row)
        kcr_p, tu_p = cons["pairings"][0][1], cons["pairings"][0][2]
        for qty, implied, an, srch, basis in (
            ("Kcr (V/rad)", kcr_p, kcr_a, kcr_s, "Kcr = Kp / 0.6 (eq 30)"),
            ("Tu (s)", tu_p, tu_a, tu_s, "Tu = 1.2 Kcr / Ki (eq 31)"),
        ):
            row = {
                "joint": joint,
                "quantity": qty,
                "paper_basis": basis,
                "ours_search": srch,
                "search_minus_analytic": srch - an,
            }
            row.update(_compare(implied, an, TOL_GAIN))
            ult_rows.append(row)
        comp[joint] = {
            "a": plant.den.tolist(),
            "b": plant.b,
            "omega_u_sq_closed_form": plant.a3 / plant.a1,
            "ku_closed_form": (plant.a2 * plant.a3 / plant.a1 - plant.a4) / plant.b,
            "omega_u_rad_s": float(wu),
            "kcr_analytic": kcr_a,
            "tu_analytic_s": tu_a,
            "kcr_search": kcr_s,
            "tu_search_s": tu_s,
            "search_step": ZN_STEP,
            "search_within_step": abs(kcr_s - kcr_a) <= ZN_STEP * (1 + 1e-9),
            "search_candidates": res.evaluations,
            "printed_gains": printed,
            "implied_kcr": kcr_p,
            "implied_tu_s": tu_p,
            "zn_invariant_printed": cons["invariant"],
        }
        both = {g: [printed[g], res.gains[g]] for g in ("Kp", "Ki", "Kd")}
        resp = step_response(plant, make_controller("pid", both), t_end=2.0, dt=DT)
        info = resp.info()
        comp[joint]["step"] = {
            lab: {k: info.to_dict(i)[k] for k in ("rise_time_s", "overshoot_pct", "ae", "itae")}
            | {"stable": bool(resp.stable[i])}
            for i, lab in enumerate(("printed", "ours"))
        }
        panels.append(
            (
                f"{name}: Z-N PID (2019 Fig 6 equivalent)",
                resp,
                [
                    "printed, 2019 Table 2: " + _gain_text(printed),
                    "ours, Algorithm 1 search: " + _gain_text(res.gains),
                ],
            )
        )
    part.tables = [
        Table(
            "2019_table2_gains",
            "2019 Table 2: Z-N PID gains on the Table 1 plants",
            f"{SRC_2019}, Table 1 (plants), Table 2 (gains), eqs 30-32",
            TOL_GAIN,
            [
                ("joint", "joint"),
                ("gain", "gain"),
                ("paper", "paper (Table 2)"),
                ("ours_from", "ours from"),
                ("ours", "ours"),
                ("rel_diff", "rel. diff"),
                ("verdict", "verdict"),
            ],
            gains_rows,
        ),
        Table(
            "2019_table2_ultimate_point",
            "2019: ultimate point implied by Table 2 vs the plant's",
            f"{SRC_2019}, Table 2 through eqs 30-31; Table 1 plants",
            TOL_GAIN,
            [
                ("joint", "joint"),
                ("quantity", "quantity"),
                ("paper", "implied by Table 2"),
                ("paper_basis", "via"),
                ("ours", "ours, analytic"),
                ("ours_search", "ours, search"),
                ("rel_diff", "rel. diff"),
                ("verdict", "verdict"),
            ],
            ult_rows,
            [
                "Analytic: Routh-Hurwitz / phase crossover (`imrac.stability.ultimate_gain`); "
                "search: Algorithm 1 with Ks = 0.01 V/rad on the simulated P-only loop "
                "(`imrac.tuning.ultimate_gain_search`)."
            ],
        ),
        Table(
            "2019_table2_consistency",
            "2019: do the Table 2 gains satisfy eqs 30-32 for any single (Kcr, Tu)?",
            f"{SRC_2019}, Table 2, eqs 30-32",
            TOL_GAIN,
            [
                ("joint", "joint"),
                ("equations", "(Kcr, Tu) from"),
                ("kcr", "Kcr"),
                ("tu_s", "Tu (s)"),
                ("predicts", "predicts"),
                ("paper", "printed"),
                ("ours", "predicted"),
                ("rel_diff", "rel. diff"),
                ("invariant", "Ki·Kd/Kp² (Z-N: 0.25)"),
                ("verdict", "verdict"),
            ],
            cons_rows,
        ),
    ]
    part.computations["2019_ultimate"] = comp
    part.figures.append(
        _Figure(
            "fig6_2019_zn_step_responses.png",
            "2019 Fig 6 equivalent: unit-step responses of the 2019 plants under the printed "
            "Table 2 PID gains and under our Z-N gains (ideal continuous loop, 2 s).",
            lambda: _step_panels_figure(panels, xlim=(0.0, 1.0)),
        )
    )
    for joint in JOINTS:
        c = comp[joint]
        part.findings.append(_finding_2019(joint, c))
    part.settings.append(
        f"2019: Algorithm 1 ultimate-gain search, Ks = {ZN_STEP} V/rad, 5 s per candidate "
        "at 1 ms, sustained oscillation = amplitude ratio per period ≥ 1 − 1e-4; analytic "
        "cross-check by Routh-Hurwitz."
    )
    return part


def _gain_text(g: Mapping[str, float]) -> str:
    return ", ".join(f"{k}={v:.4g}" for k, v in g.items())


def _finding_2019(joint: str, c: Mapping[str, Any]) -> str:
    p = c["printed_gains"]
    kcr, tu = c["implied_kcr"], c["implied_tu_s"]
    kd_pred = 3.0 * kcr * tu / 40.0
    a1, a2, a3, a4 = c["a"]
    return (
        f"**2019 {joint}.** Eq 30: Kcr = Kp/0.6 = {p['Kp']}/0.6 = {kcr:.4f}. "
        f"Eq 31: Tu = 1.2·Kcr/Ki = 1.2·{kcr:.4f}/{p['Ki']} = {tu:.4f} s. "
        f"Eq 32 then gives Kd = 3·Kcr·Tu/40 = {kd_pred:.4f}; printed {p['Kd']}, "
        f"{100 * abs(1 - p['Kd'] / kd_pred):.1f} % "
        f"{'below' if p['Kd'] < kd_pred else 'above'} that. Whatever Kcr and Tu, "
        f"eqs 30-32 give Ki·Kd/Kp² = 1.2·0.075/0.36 = 0.25; the printed gains give "
        f"{p['Ki']}·{p['Kd']}/{p['Kp']}² = {c['zn_invariant_printed']:.4f}, so no single "
        f"(Kcr, Tu) produces Table 2. The plant itself (Table 1, b = {c['b']}, "
        f"a = {a1}, {a2}, {a3}, {a4}): ω_u² = a3/a1 = {c['omega_u_sq_closed_form']:.6g}, "
        f"Tu = 2π/ω_u = {c['tu_analytic_s']:.5f} s, Ku = (a2·a3/a1 − a4)/b = "
        f"{c['ku_closed_form']:.5f} V/rad (search: {c['kcr_search']:.4g} V/rad, "
        f"{c['tu_search_s']:.5f} s, within Ks = {c['search_step']} of the analytic value: "
        f"{'yes' if c['search_within_step'] else 'NO'}). The printed gains imply Kcr = "
        f"{kcr:.4f} ({kcr / c['kcr_analytic']:.3g} × Ku) and Tu = {tu:.4f} s "
        f"({tu / c['tu_analytic_s']:.3g} × Tu)."
    )


# --- 2023: Tables 3, 4, 5, Figs 2, 4, 6 -----------------------------------------------------
@dataclass
class _Joint2023:
    joint: str
    plant: JointModel
    printed: dict[str, dict[str, float]]
    tuned: dict[str, TuningResult]
    saturated: TuningResult
    printed_itae: dict[str, float]


def _e_ss(plant: JointModel, k: float) -> float:
    """Steady-state error of the PD loop on the type-0 joint: ``a4 / (a4 + K b)``."""
    return plant.a4 / (plant.a4 + k * plant.b)


def _horizon_for(plant: JointModel, gains: Mapping[str, float], target: float) -> float | None:
    """Horizon T* (s) at which the ITAE of ``gains`` first reaches ``target`` (fine grid)."""
    resp = step_response(plant, PD(gains["K"], gains["Lambda"]), t_end=0.1, dt=1e-5)
    t = resp.time
    f = t * np.abs(1.0 - resp.outputs[0])
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])
    k = np.flatnonzero(cum >= target)
    if k.size == 0 or k[0] == 0:
        return None
    i = int(k[0])
    return float(np.interp(target, cum[i - 1 : i + 1], t[i - 1 : i + 1]))


def _paper2023(seed: int, sat_options: PSOOptions) -> _Part:
    part = _Part()
    joints: list[_Joint2023] = []
    for joint in JOINTS:
        name = f"amiri2023:{joint}"
        plant = get_preset(name)
        printed = {"ga": _printed(name, "GA"), "pso": _printed(name, "PSO")}
        tuned = {
            "ga": tune(plant, "ga", t_end=T_END, dt=DT, rng=np.random.default_rng(seed)),
            "pso": tune(plant, "pso", t_end=T_END, dt=DT, rng=np.random.default_rng(seed)),
        }
        tuned["zn"] = tune(plant, "zn", controller="pd", t_end=T_END, dt=DT, zn_step=ZN_STEP)
        sat = tune(
            plant, "pso", controller="pd", t_end=T_END, dt=DT, saturate=True,
            rng=np.random.default_rng(seed), pso_options=sat_options,
        )  # fmt: skip
        obj = StepObjective(plant, "pd", criterion="itae", t_end=T_END, dt=DT)
        vals = obj(np.array([[printed[m]["K"], printed[m]["Lambda"]] for m in ("ga", "pso")]))
        joints.append(
            _Joint2023(
                joint, plant, printed, tuned, sat, {"ga": float(vals[0]), "pso": float(vals[1])}
            )
        )
        for m in ("ga", "pso"):
            part.histories[f"2023_{joint}_{m}"] = [float(v) for v in tuned[m].history]
        part.histories[f"2023_{joint}_pso_saturated"] = [float(v) for v in sat.history]

    # Step responses (view (a), 10 s): printed GA, printed PSO, our GA, our PSO, our Z-N.
    responses: dict[str, StepResponse] = {}
    fine: dict[str, StepResponse] = {}
    labels: dict[str, list[str]] = {}
    sets: dict[str, list[dict[str, float]]] = {}
    for j in joints:
        sets[j.joint] = [
            j.printed["ga"],
            j.printed["pso"],
            j.tuned["ga"].gains,
            j.tuned["pso"].gains,
            j.tuned["zn"].gains,
        ]
        labels[j.joint] = [
            "printed GA (Table 3)",
            "printed PSO (Table 4)",
            "ours GA",
            "ours PSO",
            "ours Z-N (PD map)",
        ]
        batch = {g: [s[g] for s in sets[j.joint]] for g in ("K", "Lambda")}
        responses[j.joint] = step_response(
            j.plant, make_controller("pd", batch), t_end=T_END, dt=DT
        )
        # Rise times of a few ms are a few samples at 1 ms: measured on a 10 µs grid too.
        fine[j.joint] = step_response(
            j.plant, make_controller("pd", batch), t_end=FINE_T_END, dt=FINE_DT
        )

    part.tables.extend(_tables_3_4(joints))
    obj_table, obj_comp = _objective_table(joints, responses)
    part.tables.append(obj_table)
    part.tables.append(_convergence_table(joints))
    part.tables.append(_table5(joints, responses, fine))
    act_table, act_comp = _actuator_table(joints, sat_options)
    part.tables.append(act_table)
    part.computations["2023_objective"] = obj_comp
    part.computations["2023_boundary"] = _boundary_probe(joints)
    part.computations["2023_actuator"] = act_comp
    part.computations["2023_table5_floor"] = _table5_floor(joints, responses)
    part.computations["2023_closed_loop_poles"] = {
        j.joint: {
            m: [[float(z.real), float(z.imag)] for z in responses[j.joint].poles[i]]
            for i, m in enumerate(("ga", "pso"))
        }
        for j in joints
    }
    part.computations["2023_first_reach"] = {
        j.joint: {m: _first_reach(fine[j.joint], i) for i, m in enumerate(("ga", "pso"))}
        for j in joints
    }
    part.computations["2023_rise"] = {
        j.joint: {
            m: float(fine[j.joint].info().rise_time_s[i]) for i, m in enumerate(("ga", "pso"))
        }
        for j in joints
    }
    part.findings.extend(_findings_2023(part.computations, joints, act_table.rows))
    part.settings.append(
        f"2023: ITAE of the unit-step error (eqs 7-8), ideal continuous loop C G/(1 + C G), "
        f"horizon {T_END:g} s at {DT * 1e3:g} ms (trapezoid rule); PD law u = K(e + Λ ė). "
        "GA 40 genes × 400 generations, 5 % elite; PSO 30 particles × 150 iterations "
        "(the paper's settings; the other constants are `imrac.tuning` defaults: "
        "GAOptions(), PSOOptions()). Search box K ∈ [0, 10] V/rad, Λ ∈ [0, 25] s "
        "(`default_bounds('pd')`; the paper prints none). Z-N on the PD law: "
        "`zn_pd_gains`, K = 0.6 Kcr, Λ = Kd/Kp = Tu/8 (the Z-N integral has nowhere to go)."
    )
    part.settings.append(
        f"2023 actuator-aware variant: PSO only, {sat_options.particles} particles × "
        f"{sat_options.iterations} iterations (reduced from 30 × 150 to keep the run short: "
        "each population call simulates 10,001 sequential samples of the sampled loop), "
        f"±{V_MAX:g} V saturation, 1 kHz ZOH, 2 ms derivative filter, no PWM quantisation."
    )

    def fig_convergence(method: str) -> Any:
        from .plotting import new_figure, plot_history

        fig, axes = new_figure(1, 2)
        for ax, j in zip(axes[0], joints, strict=True):
            plot_history(ax, j.tuned[method].history, f"ours, {METHOD_LABEL[method]} (seed {seed})")
            paper_v = PAPER_2023_FINAL_OBJECTIVE[(j.joint, method)]
            ax.axhline(paper_v, color="C3", ls="--", label=f"paper's final value {paper_v:.2g}")
            ax.axhline(
                j.printed_itae[method], color="C2", ls=":",
                label=f"ITAE of printed gains {j.printed_itae[method]:.3g}",
            )  # fmt: skip
            ax.set_title(f"amiri2023:{j.joint}: {METHOD_LABEL[method]} best ITAE per iteration")
            ax.set_ylabel("best ITAE (10 s)")
            ax.legend(loc="best", fontsize="small")
        fig.tight_layout()
        return fig

    def fig_steps() -> Any:
        panels = []
        for j in joints:
            r = responses[j.joint]
            panels.append(
                (f"amiri2023:{j.joint}: printed gains", _subset(r, [0, 1]), labels[j.joint][:2])
            )
        for j in joints:
            r = responses[j.joint]
            panels.append(
                (f"amiri2023:{j.joint}: ours", _subset(r, [2, 3, 4]), labels[j.joint][2:])
            )
        return _step_panels_figure(panels, xlim=None)

    def fig_actuator() -> Any:
        from .plotting import new_figure, plot_history, plot_step

        fig, axes = new_figure(2, 2)
        for col, j in enumerate(joints):
            ax = axes[0][col]
            plot_history(ax, j.saturated.history, "ours, PSO on the ±12 V sampled loop")
            ax.set_title(f"amiri2023:{j.joint}: actuator-aware PSO")
            ax.set_ylabel("best ITAE (10 s, saturated)")
            ax.legend(loc="best", fontsize="small")
            gsets = [j.printed["ga"], j.printed["pso"], j.saturated.gains]
            batch = {g: [s[g] for s in gsets] for g in ("K", "Lambda")}
            resp = step_response(
                j.plant, make_controller("pd", batch), t_end=T_END, dt=DT, view="sampled",
                actuator=ActuatorChain(v_max=V_MAX, pwm_bits=None),
            )  # fmt: skip
            plot_step(
                resp, axes[1][col],
                labels=["printed GA", "printed PSO", "ours, actuator-aware PSO"],
            )  # fmt: skip
            axes[1][col].set_title(f"amiri2023:{j.joint}: ±12 V sampled loop (1 kHz)")
        fig.tight_layout()
        return fig

    part.figures.extend(
        [
            _Figure(
                "fig2_ga_convergence.png",
                "2023 Fig 2 equivalent: best ITAE per GA generation (ours), with the paper's "
                "reported final value and the ITAE of the printed Table 3 gains.",
                lambda: fig_convergence("ga"),
            ),
            _Figure(
                "fig4_pso_convergence.png",
                "2023 Fig 4 equivalent: best ITAE per PSO iteration (ours), with the paper's "
                "reported final value and the ITAE of the printed Table 4 gains.",
                lambda: fig_convergence("pso"),
            ),
            _Figure(
                "fig6_step_responses.png",
                "2023 Fig 6 equivalent: unit-step responses (ideal continuous loop, 10 s) "
                "with the printed GA/PSO gains (top) and with our GA, PSO and Z-N gains "
                "(bottom).",
                fig_steps,
            ),
            _Figure(
                "actuator_aware_pso.png",
                "Actuator-aware tuning: PSO convergence on the ±12 V sampled loop (top) and "
                "the sampled ±12 V step responses of the printed gains and of ours (bottom).",
                fig_actuator,
            ),
        ]
    )
    return part


def _subset(resp: StepResponse, idx: Sequence[int]) -> StepResponse:
    """The members ``idx`` of a batched response (for separate figure panels)."""
    i = list(idx)
    return StepResponse(
        time=resp.time,
        outputs=resp.outputs[i],
        inputs=None if resp.inputs is None else resp.inputs[i],
        stable=resp.stable[i],
        poles=resp.poles[i],
        final_value=resp.final_value[i],
        view=resp.view,
        labels=tuple(resp.labels[k] if k < len(resp.labels) else "" for k in i),
        loop_num=resp.loop_num[i],
        loop_den=resp.loop_den[i],
    )


def _step_panels_figure(
    panels: Sequence[tuple[str, StepResponse, Sequence[str]]], *, xlim: tuple[float, float] | None
) -> Any:
    from .plotting import step_figure

    fig = step_figure(panels)
    if xlim is not None:
        for ax in fig.axes:
            ax.set_xlim(*xlim)
    return fig


def _tables_3_4(joints: Sequence[_Joint2023]) -> list[Table]:
    out = []
    for method, num in (("ga", 3), ("pso", 4)):
        rows = []
        for j in joints:
            res = j.tuned[method]
            at = res.extra.get("at_bound") or []
            for g in ("K", "Lambda"):
                row: dict[str, Any] = {"joint": j.joint, "gain": g}
                row.update(_compare(j.printed[method][g], res.gains[g], TOL_GAIN))
                row["at_bound"] = [a for a in at if a.split("=")[0] == g]
                if row["verdict"] == DIFFERS and row["at_bound"]:
                    row["reason"] = (
                        "our optimum is on the search-box boundary: the unsaturated ITAE keeps "
                        "falling as the gains grow (no interior optimum)"
                    )
                rows.append(row)
            rows.append(
                {
                    "joint": j.joint,
                    "gain": "ITAE (10 s)",
                    "paper": None,
                    "ours": res.objective,
                    "rel_diff": None,
                    "verdict": NOT_PRINTED,
                    "printed_gains_itae": j.printed_itae[method],
                }
            )
        out.append(
            Table(
                f"2023_table{num}_{method}",
                f"2023 Table {num}: {METHOD_LABEL[method]} gains",
                f"{SRC_2023}, Table {num}; objective eqs 7-8",
                TOL_GAIN,
                [
                    ("joint", "joint"),
                    ("gain", "gain"),
                    ("paper", "paper"),
                    ("ours", "ours"),
                    ("rel_diff", "rel. diff"),
                    ("at_bound", "ours on bound"),
                    ("printed_gains_itae", "ITAE of printed gains"),
                    ("verdict", "verdict"),
                ],
                rows,
                [
                    "ITAE rows: our optimiser's best ITAE, and the printed gains scored by the "
                    "same objective (ours: 10 s, 1 ms, ideal continuous loop)."
                ],
            )
        )
    return out


def _objective_table(
    joints: Sequence[_Joint2023], responses: Mapping[str, StepResponse]
) -> tuple[Table, dict[str, Any]]:
    rows = []
    comp: dict[str, Any] = {}
    for j in joints:
        r = responses[j.joint]
        t = r.time
        tw = t * trapezoid_weights(t)
        horizon_sq_half = float(tw.sum())  # = T^2 / 2 (exact for the trapezoid rule)
        for i, method in enumerate(("ga", "pso")):
            g = j.printed[method]
            paper_v = PAPER_2023_FINAL_OBJECTIVE[(j.joint, method)]
            e_ss = _e_ss(j.plant, g["K"])
            steady = e_ss * horizon_sq_half
            transient = float(tw @ np.abs(r.outputs[i] - r.final_value[i]))
            itae = j.printed_itae[method]
            e_needed = paper_v / horizon_sq_half
            k_needed = j.plant.a4 * (1.0 / e_needed - 1.0) / j.plant.b
            t_star = _horizon_for(j.plant, g, paper_v)
            row: dict[str, Any] = {"joint": j.joint, "method": METHOD_LABEL[method]}
            row.update(_compare(paper_v, itae, TOL_METRIC))
            row.update(
                ours_tuned=j.tuned[method].objective,
                e_ss=e_ss,
                steady_part=steady,
                transient_part=transient,
                lower_bound=steady - transient,
                k_needed=k_needed,
                horizon_for_paper_value_s=t_star,
            )
            if row["verdict"] == DIFFERS:
                row["verdict"] = CANNOT
                row["reason"] = (
                    f"PD on a type-0 joint leaves e_ss = a4/(a4 + K b) = {e_ss:.4g}; over "
                    f"{T_END:g} s that alone contributes e_ss·T²/2 = {steady:.4g} "
                    f"(ITAE ≥ {steady - transient:.4g} after the transient {transient:.3g}); "
                    f"the printed {paper_v:.2g} needs K ≈ {k_needed:.3g} V/rad"
                )
            rows.append(row)
            comp[f"{j.joint}_{method}"] = {
                "printed_gains": g,
                "a4": j.plant.a4,
                "b": j.plant.b,
                "horizon_s": T_END,
                "horizon_sq_half": horizon_sq_half,
                "e_ss": e_ss,
                "steady_part": steady,
                "transient_part": transient,
                "lower_bound": steady - transient,
                "itae_printed_gains": itae,
                "itae_from_step_response": float(r.info().to_dict(i)["itae"]),
                "bound_holds": itae >= steady - transient - 1e-12,
                "paper_value": paper_v,
                "e_ss_needed": e_needed,
                "k_needed": k_needed,
                "horizon_for_paper_value_s": t_star,
            }
    table = Table(
        "2023_final_objective",
        "2023 Figs 2 and 4: final objective values",
        f"{SRC_2023}, §3.2-3.3 text below Figs 2 and 4 (values), Tables 3-4 (gains), eqs 7-8",
        TOL_METRIC,
        [
            ("joint", "joint"),
            ("method", "method"),
            ("paper", "paper's final f_obj"),
            ("ours", "ITAE of printed gains"),
            ("rel_diff", "rel. diff"),
            ("ours_tuned", "ITAE of our gains"),
            ("e_ss", "e_ss (printed K)"),
            ("k_needed", "K for paper value"),
            ("horizon_for_paper_value_s", "T* (s)"),
            ("verdict", "verdict"),
        ],
        rows,
        [
            "ITAE of printed gains: eqs 7-8 exactly as printed (unit step, ideal continuous "
            "loop), 10 s at 1 ms. K for paper value: the K whose steady-state error alone "
            "gives the paper's value over 10 s, K = a4 (T²/(2 f) − 1)/b. T*: the horizon over "
            "which the printed gains' ITAE equals the paper's value (10 µs grid)."
        ],
    )
    return table, comp


def _convergence_table(joints: Sequence[_Joint2023]) -> Table:
    rows = []
    for j in joints:
        for method in ("ga", "pso"):
            res = j.tuned[method]
            row: dict[str, Any] = {"joint": j.joint, "method": METHOD_LABEL[method]}
            row.update(
                _compare(
                    float(PAPER_2023_CONVERGENCE_ITERATIONS[(j.joint, method)]),
                    float(_converged_at(res.history)),
                    TOL_METRIC,
                )
            )
            row.update(
                iterations_run=len(res.history) - 1,
                final_objective=res.objective,
                paper_final_objective=PAPER_2023_FINAL_OBJECTIVE[(j.joint, method)],
            )
            row["reason"] = (
                "iteration counts depend on the random seed; the paper's curves converge "
                f"'to zero', ours to {res.objective:.4g} at the box corner"
            )
            rows.append(row)
    return Table(
        "2023_convergence",
        "2023 Figs 2 and 4: iterations to converge",
        f"{SRC_2023}, §3.2 ('GA needs 166 iterations'), §3.3 ('after 70 and 50 iterations')",
        TOL_METRIC,
        [
            ("joint", "joint"),
            ("method", "method"),
            ("paper", "paper (iterations)"),
            ("ours", "ours (iterations)"),
            ("rel_diff", "rel. diff"),
            ("final_objective", "our final ITAE"),
            ("paper_final_objective", "paper's final f_obj"),
            ("verdict", "verdict"),
        ],
        rows,
        [
            f"Ours: first iteration whose best ITAE is within {100 * CONVERGED_REL:g} % "
            "of the final."
        ],
    )


def _table5(
    joints: Sequence[_Joint2023],
    responses: Mapping[str, StepResponse],
    fine: Mapping[str, StepResponse],
) -> Table:
    rows = []
    for j in joints:
        info = responses[j.joint].info()
        per = [info.to_dict(i) for i in range(5)]
        fine_rise = fine[j.joint].info().rise_time_s
        for i, d in enumerate(per):
            d["rise_time_1ms_s"] = d["rise_time_s"]
            if math.isfinite(float(fine_rise[i])):
                d["rise_time_s"] = float(fine_rise[i])
        # member index: printed GA 0, printed PSO 1, ours GA 2, ours PSO 3, ours Z-N 4
        for method, i_printed, i_ours in (("ga", 0, 2), ("pso", 1, 3), ("zn", 4, 4)):
            paper_ae, paper_rise = PAPER_2023_TABLE5[(j.joint, method)]
            for metric, key, paper_v in (
                ("AE (rad)", "ae", paper_ae),
                ("rise time (s)", "rise_time_s", paper_rise),
            ):
                row: dict[str, Any] = {
                    "joint": j.joint,
                    "method": METHOD_LABEL[method],
                    "metric": metric,
                    "ours_gains": (
                        "ours (Z-N PD map; the paper prints no Z-N gains)"
                        if method == "zn"
                        else f"printed (Table {3 if method == 'ga' else 4})"
                    ),
                }
                row.update(_compare(paper_v, per[i_printed][key], TOL_METRIC))
                if key == "rise_time_s":
                    row["ours_1ms_grid"] = per[i_printed]["rise_time_1ms_s"]
                if method != "zn" and key == "ae":
                    r = responses[j.joint]
                    e_ss = _e_ss(j.plant, j.printed[method]["K"])
                    floor = e_ss - float(
                        np.mean(np.abs(r.outputs[i_printed] - r.final_value[i_printed]))
                    )
                    row["ae_floor"] = floor
                    row["horizons_matching_paper_s"] = _ae_horizons(r, i_printed, paper_v)
                    if row["verdict"] == DIFFERS:
                        row["reason"] = (
                            f"over 10 s AE ≥ e_ss − mean|y − y_ss| = {floor:.4g} "
                            f"(e_ss = a4/(a4 + K b) = {e_ss:.4g}); the running mean of |e| "
                            f"equals the printed {paper_v} only at T = "
                            f"{_fmt(row['horizons_matching_paper_s'])} s"
                        )
                if method != "zn" and key == "rise_time_s":
                    r = fine[j.joint]
                    t100 = _first_reach(r, i_printed)
                    row["first_reaches_final_s"] = t100
                    if row["verdict"] == DIFFERS and t100 is not None and t100 < 0.1 * paper_v:
                        fast = float(np.max(np.abs(r.poles[i_printed])))
                        row["verdict"] = CANNOT
                        row["reason"] = (
                            f"the closed loop's fast pair (|s| = {fast:.4g} rad/s) sets the "
                            f"rise: the response first reaches its final value at "
                            f"{t100 * 1e3:.3g} ms, so no first-crossing rise time can be "
                            f"{paper_v} s; the slow pole sits next to the PD zero −1/Λ and "
                            "only shapes the tail"
                        )
                row["ours_tuned"] = per[i_ours][key]
                row["rel_diff_tuned"] = rel_diff(paper_v, per[i_ours][key])
                rows.append(row)
    return Table(
        "2023_table5",
        "2023 Table 5: AE and rise time of the unit-step responses",
        f"{SRC_2023}, Table 5; gains from Tables 3-4",
        TOL_METRIC,
        [
            ("joint", "joint"),
            ("method", "method"),
            ("metric", "metric"),
            ("paper", "paper"),
            ("ours_gains", "ours with gains"),
            ("ours", "ours"),
            ("rel_diff", "rel. diff"),
            ("ours_tuned", "ours, our tuned gains"),
            ("rel_diff_tuned", "rel. diff (tuned)"),
            ("verdict", "verdict"),
        ],
        rows,
        [
            "AE: mean of |1 − y| over the 10,001 samples of 10 s (`StepInfo.ae`); rise time: "
            "10-90 % of the final value, interpolated, measured on a 10 µs grid over the first "
            f"{FINE_T_END:g} s (the 1 ms value is in tables.json as `ours_1ms_grid`: rises of a "
            "few samples are grid-limited there). Ideal continuous loop C G/(1 + C G). "
            "Z-N on the 2023 PD law: Z-N gains from our Algorithm 1 search mapped by "
            "`zn_pd_gains` (K = 0.6 Kcr, Λ = Tu/8); the paper does not say how it mapped them. "
            "The verdict compares the paper with the 'ours' column."
        ],
    )


def _ae_horizons(resp: StepResponse, i: int, target: float) -> list[float]:
    """Horizons T (s) at which the AE (mean |e| over the samples up to T) equals ``target``."""
    e = np.abs(1.0 - resp.outputs[i])
    ae = np.cumsum(e) / np.arange(1, e.size + 1)
    d = ae - target
    k = np.flatnonzero(np.sign(d[1:]) != np.sign(d[:-1]))
    t = resp.time
    return [float(t[n] - d[n] * (t[n + 1] - t[n]) / (d[n + 1] - d[n])) for n in k]


def _first_reach(resp: StepResponse, i: int) -> float | None:
    """Time (s) the response first reaches its final value (linear interpolation)."""
    y, yf, t = resp.outputs[i], float(resp.final_value[i]), resp.time
    if not math.isfinite(yf):
        return None
    k = np.flatnonzero(y >= yf)
    if k.size == 0:
        return None
    n = int(k[0])
    if n == 0:
        return float(t[0])
    return float(np.interp(yf, y[n - 1 : n + 1], t[n - 1 : n + 1]))


def _table5_floor(
    joints: Sequence[_Joint2023], responses: Mapping[str, StepResponse]
) -> dict[str, Any]:
    """AE >= e_ss - mean|y - y_ss| (triangle inequality) for the printed gains."""
    out: dict[str, Any] = {}
    for j in joints:
        r = responses[j.joint]
        for i, method in enumerate(("ga", "pso")):
            e_ss = _e_ss(j.plant, j.printed[method]["K"])
            spread = float(np.mean(np.abs(r.outputs[i] - r.final_value[i])))
            out[f"{j.joint}_{method}"] = {
                "e_ss": e_ss,
                "mean_abs_y_minus_yss": spread,
                "ae_floor": e_ss - spread,
                "ae_ours": float(r.info().to_dict(i)["ae"]),
                "ae_paper": PAPER_2023_TABLE5[(j.joint, method)][0],
                "horizons_s": _ae_horizons(r, i, PAPER_2023_TABLE5[(j.joint, method)][0]),
            }
    return out


def _boundary_probe(joints: Sequence[_Joint2023]) -> dict[str, Any]:
    """Is there an interior optimum?  Unsaturated: ITAE at the box corner scaled by 1..8.
    Saturated: best ITAE over a Λ grid at K = 10 ... 40 (one population call per joint)."""
    out: dict[str, Any] = {}
    scales = [1.0, 2.0, 4.0, 8.0]
    lam_grid = np.geomspace(0.005, 0.5, 12)
    k_grid = [10.0, 12.5, 15.0, 20.0, 40.0]
    for j in joints:
        unsat = StepObjective(j.plant, "pd", criterion="itae", t_end=T_END, dt=DT)
        corner = np.array([[10.0 * s, 25.0 * s] for s in scales])
        vu = unsat(corner)
        sat = StepObjective(j.plant, "pd", criterion="itae", t_end=T_END, dt=DT, saturate=True)
        cand = np.array([[k, lam] for k in k_grid for lam in lam_grid])
        vs = sat(cand).reshape(len(k_grid), lam_grid.size)
        best = np.argmin(vs, axis=1)
        zplant = ZOHPlant(as_plant_batch(j.plant).broadcast_to(cand.shape[0]), DT)
        zp = sampled_loop_poles(zplant, PD(cand[:, 0], cand[:, 1], dt=DT, u_max=None))
        radius = np.max(np.abs(zp), axis=-1).reshape(len(k_grid), lam_grid.size)
        out[j.joint] = {
            "unsaturated": [
                {"K": float(k), "Lambda": float(lam), "itae": float(v)}
                for (k, lam), v in zip(corner, vu, strict=True)
            ],
            "saturated_best_over_lambda_grid": [
                {
                    "K": k,
                    "Lambda": float(lam_grid[b]),
                    "itae": float(vs[n, b]),
                    "sampled_max_abs_z": float(radius[n, b]),
                    "min_max_abs_z_over_grid": float(radius[n].min()),
                    "stable_lambdas": int(np.sum(radius[n] < 1.0)),
                }
                for n, (k, b) in enumerate(zip(k_grid, best, strict=True))
            ],
            "saturated_tuned": {
                "gains": j.saturated.gains,
                "itae": j.saturated.objective,
                "at_bound": j.saturated.extra.get("at_bound"),
            },
            "lambda_grid": lam_grid.tolist(),
        }
    return out


def _actuator_table(
    joints: Sequence[_Joint2023], sat_options: PSOOptions
) -> tuple[Table, dict[str, Any]]:
    rows = []
    comp: dict[str, Any] = {}
    for j in joints:
        entries = [
            ("printed GA (Table 3)", j.printed["ga"], None),
            ("printed PSO (Table 4)", j.printed["pso"], None),
            ("ours GA (unsaturated)", j.tuned["ga"].gains, j.tuned["ga"].extra.get("at_bound")),
            ("ours PSO (unsaturated)", j.tuned["pso"].gains, j.tuned["pso"].extra.get("at_bound")),
            ("ours Z-N (PD map)", j.tuned["zn"].gains, None),
            (
                f"ours PSO, ±12 V ({sat_options.particles}×{sat_options.iterations})",
                j.saturated.gains,
                j.saturated.extra.get("at_bound"),
            ),
        ]
        x = np.array([[g["K"], g["Lambda"]] for _, g, _ in entries])
        unsat = StepObjective(j.plant, "pd", criterion="itae", t_end=T_END, dt=DT)(x)
        sat = StepObjective(
            j.plant, "pd", criterion="itae", t_end=T_END, dt=DT, saturate=True, v_max=V_MAX
        )(x)
        n = x.shape[0]
        zplant = ZOHPlant(as_plant_batch(j.plant).broadcast_to(n), DT)
        zp = sampled_loop_poles(zplant, PD(x[:, 0], x[:, 1], dt=DT, u_max=None))
        radius = np.max(np.abs(zp), axis=-1)
        for (label, g, at), vu, vs, rad in zip(entries, unsat, sat, radius, strict=True):
            rows.append(
                {
                    "joint": j.joint,
                    "gains_from": label,
                    "K": g["K"],
                    "Lambda": g["Lambda"],
                    "itae_unsaturated": float(vu),
                    "paper": None,
                    "ours": float(vs),
                    "rel_diff": None,
                    "sampled_max_abs_z": float(rad),
                    "sampled_stable": bool(rad < 1.0),
                    "at_bound": at or [],
                    "verdict": NOT_IN_PAPER,
                }
            )
        comp[j.joint] = {
            "options": dict(sat_options.__dict__),
            "gains": j.saturated.gains,
            "objective": j.saturated.objective,
            "evaluations": j.saturated.evaluations,
            "at_bound": j.saturated.extra.get("at_bound"),
        }
    table = Table(
        "2023_actuator_aware",
        "Actuator-aware check: every gain set on the ±12 V sampled loop",
        f"not in {SRC_2023}: the paper tunes the unsaturated continuous loop (eqs 7-8)",
        None,
        [
            ("joint", "joint"),
            ("gains_from", "gains"),
            ("K", "K"),
            ("Lambda", "Λ"),
            ("itae_unsaturated", "ITAE, ideal loop"),
            ("ours", "ITAE, ±12 V sampled"),
            ("sampled_max_abs_z", "max |z|, 1 kHz loop"),
            ("sampled_stable", "stable at 1 kHz"),
            ("at_bound", "on bound"),
            ("verdict", "verdict"),
        ],
        rows,
        [
            "±12 V sampled: the loop the motor runs (ZOH at 1 kHz, discrete PD with 2 ms "
            "derivative filter, saturation and anti-windup at 12 V, no PWM quantisation), "
            "`StepObjective(saturate=True)`. max |z|: largest closed-loop pole magnitude of the "
            "linear (unsaturated) 1 kHz sampled loop (`sampled_loop_poles`); above 1 the "
            "sampled loop is unstable and the saturated loop rings in a ±12 V limit cycle."
        ],
    )
    return table, comp


def _findings_2023(
    comp: Mapping[str, Any], joints: Sequence[_Joint2023], act: Sequence[Mapping[str, Any]]
) -> list[str]:
    out = []
    obj = comp["2023_objective"]
    for key, c in obj.items():
        joint, method = key.split("_")
        g = c["printed_gains"]
        t_star = c["horizon_for_paper_value_s"]
        t_text = f"{t_star * 1e3:.3g} ms" if t_star is not None else "more than 100 ms"
        out.append(
            f"**2023 {joint} {METHOD_LABEL[method]} objective.** PD on the type-0 joint: the "
            f"closed-loop DC gain is K b/(a4 + K b), so e_ss = a4/(a4 + K b) = "
            f"{c['a4']}/({c['a4']} + {g['K']}·{c['b']}) = {c['e_ss']:.5g}. With "
            f"|e| ≥ e_ss − |y − y_ss|, ITAE ≥ e_ss·T²/2 − ∫t|y − y_ss|dt = "
            f"{c['steady_part']:.5g} − "
            f"{c['transient_part']:.4g} = {c['lower_bound']:.5g} over T = {c['horizon_s']:g} s; "
            f"the printed gains' ITAE is {c['itae_printed_gains']:.5g} "
            f"(bound holds: {'yes' if c['bound_holds'] else 'NO'}). The paper reports "
            f"{c['paper_value']:.2g}: that needs e_ss ≤ {c['e_ss_needed']:.3g}, i.e. "
            f"K ≈ a4 (1/e_ss − 1)/b = {c['k_needed']:.3g} V/rad ({c['k_needed'] / g['K']:.3g} × "
            f"the printed K; the 12 V supply would saturate for any error above "
            f"{V_MAX / c['k_needed'] * 1e6:.3g} µrad). The printed gains reach "
            f"{c['paper_value']:.2g} only over the first {t_text}."
        )
    bnd = comp["2023_boundary"]
    for j in joints:
        b = bnd[j.joint]
        us = ", ".join(f"({p['K']:g}, {p['Lambda']:g}) → {p['itae']:.4g}" for p in b["unsaturated"])
        ss = ", ".join(
            f"K = {p['K']:g} → {p['itae']:.4g} (Λ = {p['Lambda']:.3g})"
            for p in b["saturated_best_over_lambda_grid"]
        )
        st = b["saturated_tuned"]
        best_k = [p["itae"] for p in b["saturated_best_over_lambda_grid"]]
        if all(x > y for x, y in itertools.pairwise(best_k)):
            sat_text = (
                "the saturated ITAE still falls as K grows, so even the actuator-aware "
                "problem has no interior optimum in K (e_ss = a4/(a4 + K b) keeps shrinking "
                "while the ±12 V limit bounds the transient)"
            )
        else:
            grid = b["saturated_best_over_lambda_grid"]
            ringing = [p for p in grid if p["stable_lambdas"] == 0]
            sat_text = (
                "the saturated ITAE does not keep falling with K: "
                + (
                    "at K = "
                    + ", ".join(f"{p['K']:g}" for p in ringing)
                    + " no Λ of the grid gives a stable linear 1 kHz loop (smallest max |z| "
                    + ", ".join(f"{p['min_max_abs_z_over_grid']:.4g}" for p in ringing)
                    + ") and the saturated loop rings; "
                    if ringing
                    else ""
                )
                + "here the actuator-aware optimum is bounded by sampled-loop stability near "
                "K = 10, not by the box — the K=upper flag alone does not mean a boundary "
                "optimum (we did not search beyond the box)"
            )
        grid10 = b["saturated_best_over_lambda_grid"][0]
        if grid10["itae"] < st["itae"]:
            sat_text += (
                f". The grid point (K = {grid10['K']:g}, Λ = {grid10['Lambda']:.4g}) scores "
                f"{grid10['itae']:.6g}, {100 * (st['itae'] / grid10['itae'] - 1):.2g} % below "
                "the reduced swarm's result: the short PSO run has not fully refined Λ"
            )
        out.append(
            f"**2023 {j.joint}: no interior optimum (ideal loop).** Unsaturated ITAE at the "
            f"search-box corner scaled ×1, ×2, ×4, ×8 (K, Λ) → ITAE: {us}. Our GA ends at "
            f"{_fmt(j.tuned['ga'].extra.get('at_bound'))}, our PSO at "
            f"{_fmt(j.tuned['pso'].extra.get('at_bound'))}: "
            f"the objective has no minimiser inside any box; ITAE → 0 only as K → ∞. "
            f"Actuator-aware (±12 V sampled loop) PSO: K = {st['gains']['K']:.4g}, "
            f"Λ = {st['gains']['Lambda']:.4g} s, ITAE {st['itae']:.4g}, on bound: "
            f"{_fmt(st['at_bound'])}; best over a Λ grid (12 values, 0.005-0.5 s): {ss}: "
            f"{sat_text}."
        )
    for j in joints:
        poles = comp["2023_closed_loop_poles"][j.joint]
        bits = []
        for method in ("ga", "pso"):
            pm = [complex(re, im) for re, im in poles[method]]
            slow = min(pm, key=abs)
            fast = max(pm, key=abs)
            bits.append(
                f"{METHOD_LABEL[method]} (K = {j.printed[method]['K']}, Λ = "
                f"{j.printed[method]['Lambda']}): poles {slow.real:.4g} and "
                f"{fast.real:.4g} ± {abs(fast.imag):.4g}j, PD zero −1/Λ = "
                f"{-1.0 / j.printed[method]['Lambda']:.4g}, rise time "
                f"{comp['2023_rise'][j.joint][method] * 1e3:.3g} ms (final value first reached "
                f"at {comp['2023_first_reach'][j.joint][method] * 1e3:.3g} ms) vs printed "
                f"{PAPER_2023_TABLE5[(j.joint, method)][1]} s"
            )
        out.append(
            f"**2023 {j.joint} Table 5 rise time.** Closed loop a1 s³ + a2 s² + (a3 + K Λ b) s "
            f"+ (a4 + K b) of the printed gains: " + "; ".join(bits) + ". The slow real pole "
            "almost cancels against the PD zero, so the response is set by the fast pair and "
            "rises in milliseconds; a rise time above one second (by 10-90 % or any other "
            "first-crossing definition) cannot come from these gains on eq 2 with the law of "
            "eq 6."
        )
    unstable = [f"{r['joint']} {r['gains_from']} (max |z| = {r['sampled_max_abs_z']:.4g})"
                for r in act if not r["sampled_stable"]]  # fmt: skip
    if unstable:
        out.append(
            "**Printed gains (and our unsaturated optima) at 1 kHz.** Implemented as the "
            "discrete PD the motor runs (1 ms "
            "ZOH, backward-difference derivative with a 2 ms filter), these loops are unstable: "
            + "; ".join(unstable)
            + ". Their large K Λ (derivative gain up to "
            f"{max(r['K'] * r['Lambda'] for r in act):.4g} V s/rad) is only benign in the ideal "
            "continuous loop of eqs 7-8; under ±12 V they ring in a bounded limit cycle "
            "(saturated ITAE ≈ 50 = a unit error held for 10 s)."
        )
    fl = comp["2023_table5_floor"]
    parts = [
        f"{k.split('_')[0]} {METHOD_LABEL[k.split('_')[1]]}: e_ss = {v['e_ss']:.4g}, "
        f"mean|y − y_ss| = "
        f"{v['mean_abs_y_minus_yss']:.3g}, AE ≥ {v['ae_floor']:.4g} (ours {v['ae_ours']:.4g}, "
        f"paper {v['ae_paper']})"
        for k, v in fl.items()
    ]
    out.append(
        "**2023 Table 5 AE.** AE is the mean of |e| over the horizon, and |e| ≥ e_ss − "
        "|y − y_ss|, so AE ≥ e_ss − mean|y − y_ss|: "
        + "; ".join(parts)
        + ". "
        + "AE depends on the horizon, which the paper does not print for Table 5: the "
        "running mean of |e| of the printed gains equals the printed AE at T = "
        + "; ".join(
            f"{k.split('_')[0]} {METHOD_LABEL[k.split('_')[1]]}: {_fmt(v['horizons_s'])} s"
            for k, v in fl.items()
        )
        + ". No single horizon reproduces all four, so the AE rows are 'differs' (not "
        "'cannot follow'): each is reachable with some horizon, but not with one."
    )
    return out


# --- walking experiments: 2023 Table 6, 2019 Table 3, the papers' claims ---------------------
PAPER_2023_WALK_S = 78.0  # 2023 §6: "walk forward for 78 s" (2019 prints no duration)
EXPERIMENT_DURATION_S = PAPER_2023_WALK_S  # default of reproduce(experiment_duration_s=...)
# Statistics of a simulated walk against a hardware experiment whose reference trajectory,
# adaptation gains and sampling are not printed: a loose "same size" band, not a claim of
# reproduction.
TOL_EXPERIMENT = 0.25
GAIN_CHANGE_REL = 0.05  # "nearly constant": every gain within 5 % of its initial value
SATURATION_FRACTION = 0.999  # |V| >= 0.999 x 12 V counts as saturated (as GaitResult.to_dict)
CLAIM_PRINTED_BAND = 0.005  # a printed percentage holds on the printed table if it rounds
CLAIM_OURS_BAND = 0.05  # ... and on our runs if within 5 percentage points
# 2019: "a periodic trajectory" (no amplitude, period or duration printed): `sine_reference`
# with its documented defaults, stated in the report.
SINE_2019: Mapping[str, Any] = {
    "amplitude_rad": (0.3, 0.3),
    "offset_rad": (0.0, 0.3),
    "period_s": 2.5,
}
HOLDS = "holds"
NOT_HOLD = "does not hold"
STAT_METRICS: tuple[str, str, str] = ("me", "ae", "rms")
CONTROLLER_LABEL = {
    "mrac": "MRAC",
    "imrac-zn": "IMRAC-ZN",
    "imrac": "IMRAC",
    "imrac-designed": "IMRAC, designed by imrac",
}
DESIGNED = "imrac-designed"
# The papers' IMRAC is the one initialised with their printed gains: ``imrac-paper`` in the
# product, called "imrac" inside this report (the product's ``imrac`` is designed for the
# loop that runs; see ``imrac design``).
# loop that runs; see ``imrac design``), which runs beside them as "imrac-designed".
RUN_2023: tuple[str, ...] = ("mrac", "imrac-zn", "imrac-paper", "imrac")
RUN_2019: tuple[str, ...] = ("mrac", "imrac-paper", "imrac")
# The papers' rows, by the report's names.
CONTROLLERS_2023: tuple[str, ...] = ("mrac", "imrac-zn", "imrac")
CONTROLLERS_2019: tuple[str, ...] = ("mrac", "imrac")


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


# 2023 Table 6 and 2019 Table 3: {controller: {joint: (ME, AE, RMS)}}, rad.
PAPER_2023_TABLE6: Mapping[str, Mapping[str, tuple[float, float, float]]] = {
    "mrac": {"hip": (0.2, 0.079, 0.0929), "knee": (0.3450, 0.0823, 0.1074)},
    "imrac-zn": {"hip": (0.1611, 0.0375, 0.0593), "knee": (0.3118, 0.0724, 0.1100)},
    "imrac": {"hip": (0.0488, 0.0079, 0.01318), "knee": (0.1096, 0.0199, 0.0328)},
}
PAPER_2019_TABLE3: Mapping[str, Mapping[str, tuple[float, float, float]]] = {
    "mrac": {"hip": (0.2, 0.079, 0.0929), "knee": (0.3450, 0.0823, 0.1074)},
    "imrac": {"hip": (0.0488, 0.0079, 0.0131), "knee": (0.1096, 0.0199, 0.0238)},
}
# 2023 §6, below Table 6: "it is 86% and 78% less than MRAC and IMRAC-ZN for the hip".
PAPER_2023_HIP_RMS_REDUCTION: Mapping[str, float] = {"mrac": 0.86, "imrac-zn": 0.78}
# 2019 §VII: "Average Error (AE) follows the same trend with ME and does not exceed 0.05".
PAPER_2019_AE_BOUND = 0.05

# claim id -> (paper, statement, source)
CLAIMS: Mapping[str, tuple[str, str, str]] = {
    "2023-rms-order": (
        "2023",
        "RMS: IMRAC < IMRAC-ZN < MRAC for each joint",
        "issue 4's reading of §6 and Table 6",
    ),
    "2023-imrac-lowest-rms": (
        "2023",
        "'The RMS of IMRAC is the lowest in comparison with the two other methods'",
        "§6, below Table 6",
    ),
    "2023-mrac-highest-me": (
        "2023",
        "'ME of the hip and joint by MRAC is higher than IMRAC and IMRAC-ZN'",
        "§6, below Table 6",
    ),
    "2023-hip-rms-vs-mrac": (
        "2023",
        "hip RMS of IMRAC '86% ... less than MRAC'",
        "§6, below Table 6",
    ),
    "2023-hip-rms-vs-imrac-zn": (
        "2023",
        "hip RMS of IMRAC '78% less than ... IMRAC-ZN'",
        "§6, below Table 6",
    ),
    "2023-initialised-gains-constant": (
        "2023",
        "IMRAC and IMRAC-ZN gains 'constant without considerable changes' "
        f"(ours: every gain within {100 * GAIN_CHANGE_REL:g} % of its initial value)",
        "§6, text on Fig 11",
    ),
    "2023-mrac-gains-rise": (
        "2023",
        "MRAC gains 'raised from zero' (ours: start at 0, end above "
        f"{100 * GAIN_CHANGE_REL:g} % of the IMRAC initial value of the same gain)",
        "§6, text on Fig 11",
    ),
    "2019-imrac-below-mrac": (
        "2019",
        "IMRAC below MRAC in ME, AE and RMS for each joint",
        "§VII, text on Table 3",
    ),
    "2019-ae-below-0.05": (
        "2019",
        "AE 'does not exceed 0.05' (every controller)",
        "§VII, text on Table 3",
    ),
    "2019-imrac-gains-constant": (
        "2019",
        "IMRAC PID gains 'kept ... as a constant value without significant changes' "
        f"(ours: within {100 * GAIN_CHANGE_REL:g} %)",
        "§VII, text on Fig 10",
    ),
    "2019-mrac-gains-rise": (
        "2019",
        "MRAC gains 'set to zero and raised' (ours: end above "
        f"{100 * GAIN_CHANGE_REL:g} % of the IMRAC initial value)",
        "§VII, text on Fig 10",
    ),
    "printed-mrac-rows-identical": (
        "both",
        "2023 Table 6's MRAC row equals 2019 Table 3's MRAC row (observation)",
        "2019 Table 3, 2023 Table 6",
    ),
    "printed-imrac-rows-identical": (
        "both",
        "2023 Table 6's IMRAC row equals 2019 Table 3's IMRAC row (observation)",
        "2019 Table 3, 2023 Table 6",
    ),
    "printed-statistics-consistent": (
        "both",
        "every printed row satisfies AE ≤ RMS ≤ ME and RMS² ≤ AE·ME (what any error "
        "signal satisfies)",
        "2019 Table 3, 2023 Table 6",
    ),
}

Stats = dict[str, dict[str, dict[str, float | None]]]


@dataclass
class _Experiment:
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


def _printed_stats(table: Mapping[str, Mapping[str, tuple[float, float, float]]]) -> Stats:
    return {
        c: {j: dict(zip(STAT_METRICS, v, strict=True)) for j, v in per.items()}
        for c, per in table.items()
    }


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
    radius = np.max(np.abs(sampled_loop_poles(zplant, ctrl, delay_samples=delay)), axis=-1)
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


def _run_experiment(paper: str, truth: Truth, duration_s: float, seed: int) -> _Experiment:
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
    return _Experiment(f"{paper}_{truth}", paper, truth, label, res, wall, _diagnostics(res))


def _gain_change_text(d: Mapping[str, Any]) -> str:
    bits = []
    for g, x in d["gains"].items():
        rel = x["max_rel_change"]
        rel_t = f", max change {100 * rel:.3g} %" if rel is not None and math.isfinite(rel) else ""
        bits.append(f"{g} {_fmt(x['initial'])} → {_fmt(x['final'])}{rel_t}")
    return "; ".join(bits)


def _stat_reason(exp: _Experiment, c: str, joint: str, paper: float, ours: float | None) -> str:
    d = exp.diag[c][joint]
    if ours is None:
        return f"diverged on the {exp.label}: {_gain_change_text(d)}"
    sat = f"the voltage is saturated {100 * d['saturated_share']:.3g} % of the run"
    if d["saturated_share"] < 0.5:
        return (
            f"ours {ours / paper:.3g} × the paper ({sat}); the paper's reference trajectory, "
            "adaptation gains, sampling and hardware are not printed"
        )
    return f"{sat}: {_radius_text(d)}; gains {_gain_change_text(d)}"


def _radius_text(d: Mapping[str, Any]) -> str:
    """What the 1 kHz loop radius of the initial and final gains says about saturation."""
    z0, z1 = d["sampled_max_abs_z_initial"], d["sampled_max_abs_z_final"]
    delay = d["sampled_delay_samples"]
    loop = f"linear 1 kHz loop (sensor delay {delay} sample{'' if delay == 1 else 's'})"
    if z0 is not None and z0 > 1.0:
        return (
            f"the initial gains' {loop} is unstable (max |z| = {_fmt(z0)}), so the loop rings "
            "at ±12 V from the start"
        )
    if z1 is not None and z1 > 1.0:
        return (
            f"the initial gains' {loop} is stable (max |z| = {_fmt(z0)}), but the adaptation "
            f"takes the gains to an unstable one (final max |z| = {_fmt(z1)})"
        )
    return (
        f"the {loop} is stable with the initial and the final gains (max |z| = {_fmt(z0)}, "
        f"{_fmt(z1)}): the saturation comes from large errors times the gains, not from "
        "sampled-loop instability"
    )


def _stats_table(
    key: str,
    title: str,
    source: str,
    exp: _Experiment,
    printed: Mapping[str, Mapping[str, tuple[float, float, float]]],
    other: _Experiment | None = None,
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
                row.update(_compare(printed[c][joint][m_i], ours, TOL_EXPERIMENT))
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
                cells.append(f"{_fmt(ours[c][j][m])} ({_fmt(printed[c][j][m_i])})")
        lines.append("| " + " | ".join(cells) + " |")
    return "In the paper's layout, ours (paper):\n\n" + "\n".join(lines)


def _diagnostics_table(exps: Sequence[_Experiment]) -> Table:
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
                        "gains": _gain_change_text(d),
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


def _walking_figures(exp: _Experiment, specs: Sequence[tuple[str, str, str]]) -> list[_Figure]:
    """Figures of one experiment: ``(file, caption, which)``; ``which`` is a key of
    :func:`imrac.plotting.gait_figures` or ``"tracking"`` (trajectories and errors)."""
    cache: dict[str, Any] = {}

    def draw(which: str) -> Any:
        from .plotting import gait_figures, gait_tracking_figure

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

    return [_Figure(name, caption, painter(which)) for name, caption, which in specs]


def _close_figures(cache: dict[str, Any]) -> None:
    from .plotting import close_figure

    for fig in cache.values():
        close_figure(fig)
    cache.clear()


def _walking_2023(seed: int, duration_s: float, exps: dict[str, _Experiment]) -> _Part:
    part = _Part()
    nl = _run_experiment("2023", "nonlinear", duration_s, seed)
    lin = _run_experiment("2023", "linear", duration_s, seed)
    exps[nl.key], exps[lin.key] = nl, lin
    src = f"{SRC_2023}, Table 6 (78 s walk, §6)"
    part.tables.append(
        _stats_table(
            "2023_table6_nonlinear",
            "2023 Table 6: ME, AE, RMS per joint, virtual exoskeleton",
            src,
            nl,
            PAPER_2023_TABLE6,
            lin,
        )
    )
    part.tables.append(
        _stats_table(
            "2023_table6_linear",
            "2023 Table 6: ME, AE, RMS per joint, identified models alone",
            src,
            lin,
            PAPER_2023_TABLE6,
            nl,
        )
    )
    part.computations["experiments_2023"] = {e.key: _experiment_summary(e) for e in (nl, lin)}
    ref = nl.result.reference.description
    part.settings.append(
        f"2023 Table 6 walk: `run_gait_experiment` (family amiri2023; MRAC, IMRAC-ZN, IMRAC), "
        f"{duration_s:g} s at {DT * 1e3:g} ms, reference: {ref}; initial gains "
        f"{_fmt_gains(nl.result.initial_gains)}; adaptation rates σ′ = "
        f"{_fmt(list(DEFAULT_RATES['amiri2023']))} per joint (the paper prints none). Run twice: "
        "the virtual exoskeleton (nonlinear two-link leg whose linearisation is the Table 2 "
        f"model, 8-bit PWM, ±{V_MAX:g} V, {nl.result.config.encoder_cpr}-count encoder, "
        f"noise {nl.result.config.noise_std_rad:g} rad, {nl.result.config.delay_samples}-sample "
        f"delay, {nl.result.config.disturbance_nm:g} N m interaction torque, seed {seed}) and the "
        f"identified models alone (±{V_MAX:g} V, ideal sensor). Run times {nl.wall_s:.1f} s and "
        f"{lin.wall_s:.1f} s. Beside the paper's rows, not in the paper: "
        f"{CONTROLLER_LABEL[DESIGNED]} — IMRAC initialised by `imrac design` for these models "
        "and this 1 kHz loop (gains, reference model and rates designed on the sampled, "
        "delayed, quantised, saturated loop of the nonlinear leg; docs/user-guide.md §8a), on "
        "the same walks; the claims are evaluated for it too."
    )
    part.figures.extend(
        _walking_figures(
            nl,
            [
                (
                    "fig8_2023_trajectories.png",
                    "2023 Fig 8 equivalent: desired and actual hip and knee angles, MRAC, "
                    "IMRAC-ZN, IMRAC on the virtual exoskeleton.",
                    "trajectories",
                ),
                (
                    "fig9_2023_errors.png",
                    "2023 Fig 9 equivalent: tracking errors (desired − actual).",
                    "errors",
                ),
                (
                    "fig10_2023_voltages.png",
                    "2023 Fig 10 equivalent: motor voltages (±12 V supply).",
                    "voltages",
                ),
                (
                    "fig11_2023_gains.png",
                    "2023 Fig 11 equivalent: adaptive gains K and Λ over the walk.",
                    "gains",
                ),
            ],
        )
    )
    return part


def _walking_2019(seed: int, duration_s: float, exps: dict[str, _Experiment]) -> _Part:
    part = _Part()
    nl = _run_experiment("2019", "nonlinear", duration_s, seed)
    exps[nl.key] = nl
    part.tables.append(
        _stats_table(
            "2019_table3",
            "2019 Table 3: ME, AE, RMS per joint, virtual exoskeleton",
            f"{SRC_2019}, Table 3 (§VII)",
            nl,
            PAPER_2019_TABLE3,
        )
    )
    part.computations["experiments_2019"] = {nl.key: _experiment_summary(nl)}
    part.settings.append(
        f"2019 Table 3 walk: `run_gait_experiment` (family amiri2019; MRAC, IMRAC), "
        f"{duration_s:g} s at {DT * 1e3:g} ms on the virtual exoskeleton (as for 2023), "
        f"reference: {nl.result.reference.description}. The paper prints only 'a periodic "
        "trajectory' (no amplitude, period or duration; its figures are not in the text), so "
        "we take a sinusoid, the plainest periodic reference, with `sine_reference`'s "
        "documented defaults (hip 0 ± 0.3 rad, knee 0.3 ± 0.3 rad so the knee never "
        "hyperextends, the 2.5 s stride of the 2023 walk) and "
        + (
            "the 2023 walk's duration. "
            if duration_s == PAPER_2023_WALK_S
            else f"{duration_s:g} s (shortened from the 2023 walk's {PAPER_2023_WALK_S:g} s). "
        )
        + f"Initial gains {_fmt_gains(nl.result.initial_gains)}; adaptation rates γ = "
        f"{_fmt(list(DEFAULT_RATES['amiri2019']))} (Kp, Ki, Kd; not printed). Run time "
        f"{nl.wall_s:.1f} s."
    )
    part.figures.extend(
        _walking_figures(
            nl,
            [
                (
                    "fig10_2019_gains.png",
                    "2019 Fig 10 equivalent: Kp, Ki, Kd of MRAC and IMRAC over the walk.",
                    "gains",
                ),
                (
                    "fig11_2019_trajectories_errors.png",
                    "2019 Fig 11 equivalent: desired and actual angles (top) and tracking errors "
                    "(bottom), hip and knee.",
                    "tracking",
                ),
                ("fig12_2019_voltages.png", "2019 Fig 12 equivalent: motor voltages.", "voltages"),
            ],
        )
    )
    return part


def _fmt_gains(initial: Mapping[str, Mapping[str, Mapping[str, float]]]) -> str:
    return "; ".join(
        f"{CONTROLLER_LABEL.get(c, c)} "
        + ", ".join(f"{j} ({_gain_text(g)})" for j, g in per.items())
        for c, per in initial.items()
    )


def _experiment_summary(exp: _Experiment) -> dict[str, Any]:
    return {
        "wall_time_s": exp.wall_s,
        "label": exp.label,
        "result": exp.result.to_dict(),
        "diagnostics": exp.diag,
    }


def _inf(x: float | None) -> float:
    return math.inf if x is None else float(x)


def _claim_row(
    claim: str,
    joint: str,
    on: str,
    holds: bool,
    numbers: str,
    reason: str,
    *,
    paper: float | None = None,
    ours: float | None = None,
    values: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    of, _, _ = CLAIMS[claim]
    return {
        "claim": claim,
        "paper_of": of,
        "joint": joint,
        "evaluated_on": on,
        "paper": paper,
        "ours": ours,
        "rel_diff": rel_diff(paper, ours),
        "holds": bool(holds),
        "verdict": HOLDS if holds else NOT_HOLD,
        "numbers": numbers,
        "reason": reason,
        "values": dict(values or {}),
    }


def _sources(
    paper: str, exps: Mapping[str, _Experiment]
) -> list[tuple[str, Stats, _Experiment | None]]:
    printed = PAPER_2023_TABLE6 if paper == "2023" else PAPER_2019_TABLE3
    name = "printed Table 6" if paper == "2023" else "printed Table 3"
    out: list[tuple[str, Stats, _Experiment | None]] = [(name, _printed_stats(printed), None)]
    for truth in ("nonlinear", "linear"):
        e = exps.get(f"{paper}_{truth}")
        if e is not None:
            out.append((f"ours, {e.label}", e.stats, e))
    return out


def _order_text(vals: Mapping[str, float | None]) -> str:
    return ", ".join(f"{CONTROLLER_LABEL[c]} {_fmt(v)}" for c, v in vals.items())


def _claims_2023(exps: Mapping[str, _Experiment]) -> list[dict[str, Any]]:
    rows = []
    for on, st, exp in _sources("2023", exps):
        for joint in JOINTS:
            rms = {c: st[c][joint]["rms"] for c in ("imrac", "imrac-zn", "mrac")}
            r_i, r_z, r_m = rms.values()
            diverged = [CONTROLLER_LABEL[c] for c, v in rms.items() if v is None]
            holds = not diverged and _inf(r_i) < _inf(r_z) < _inf(r_m)
            if holds:
                reason = "IMRAC < IMRAC-ZN < MRAC"
            elif diverged:
                reason = f"{', '.join(diverged)} diverged"
            else:
                fails = []
                if not _inf(r_i) < _inf(r_z):
                    fails.append(f"IMRAC {_fmt(r_i)} ≥ IMRAC-ZN {_fmt(r_z)}")
                if not _inf(r_z) < _inf(r_m):
                    fails.append(f"IMRAC-ZN {_fmt(r_z)} ≥ MRAC {_fmt(r_m)}")
                reason = "; ".join(fails)
            rows.append(
                _claim_row(
                    "2023-rms-order",
                    joint,
                    on,
                    holds,
                    "RMS: " + _order_text(rms),
                    reason,
                    values={"rms": rms},
                )
            )
            low = _inf(r_i) < _inf(r_z) and _inf(r_i) < _inf(r_m)
            rows.append(
                _claim_row(
                    "2023-imrac-lowest-rms",
                    joint,
                    on,
                    low,
                    "RMS: " + _order_text(rms),
                    (
                        "IMRAC is lowest"
                        if low
                        else "IMRAC is not lowest" + (" (it diverged)" if r_i is None else "")
                    )
                    + (" (a diverged controller counts as highest)" if diverged else ""),
                    values={"rms": rms},
                )
            )
            if DESIGNED in st:
                # The same claim for IMRAC designed by imrac (not the paper's controller).
                rd = {"imrac-designed": st[DESIGNED][joint]["rms"], "imrac-zn": r_z, "mrac": r_m}
                low_d = _inf(rd[DESIGNED]) < _inf(r_z) and _inf(rd[DESIGNED]) < _inf(r_m)
                rows.append(
                    _claim_row(
                        "2023-imrac-lowest-rms", joint, f"{on}; {CONTROLLER_LABEL[DESIGNED]}",
                        low_d, "RMS: " + _order_text(rd),
                        "IMRAC designed by imrac is lowest" if low_d
                        else "IMRAC designed by imrac is not lowest",
                        values={"rms": rd},
                    )
                )  # fmt: skip
            me = {c: st[c][joint]["me"] for c in ("mrac", "imrac-zn", "imrac")}
            high = _inf(me["mrac"]) > _inf(me["imrac-zn"]) and _inf(me["mrac"]) > _inf(me["imrac"])
            rows.append(
                _claim_row(
                    "2023-mrac-highest-me",
                    joint,
                    on,
                    high,
                    "ME: " + _order_text(me),
                    ("MRAC's ME is highest" if high else "MRAC's ME is not the highest")
                    + (" (a diverged controller counts as highest)" if diverged else ""),
                    values={"me": me},
                )
            )
        band = CLAIM_PRINTED_BAND if exp is None else CLAIM_OURS_BAND
        for other, claim in (
            ("mrac", "2023-hip-rms-vs-mrac"),
            ("imrac-zn", "2023-hip-rms-vs-imrac-zn"),
        ):
            r_i, r_o = st["imrac"]["hip"]["rms"], st[other]["hip"]["rms"]
            red = 1.0 - r_i / r_o if r_i is not None and r_o is not None and r_o > 0 else None
            claimed = PAPER_2023_HIP_RMS_REDUCTION[other]
            rounds = ": the printed percentage rounds it" if exp is None else ""
            holds = red is not None and abs(red - claimed) <= band
            rows.append(
                _claim_row(
                    claim,
                    "hip",
                    on,
                    holds,
                    f"1 − {_fmt(r_i)}/{_fmt(r_o)} = {_pct_plain(red)}",
                    (
                        f"{_pct_plain(red)} vs the claimed {100 * claimed:g} % (band ±"
                        f"{100 * band:g} points{rounds})"
                        if red is not None
                        else "a controller diverged"
                    ),
                    paper=claimed,
                    ours=red,
                    values={"rms_imrac": r_i, "rms_other": r_o, "band": band},
                )
            )
        if exp is not None:
            rows.extend(_gain_claims(exp, "2023", ("imrac-zn", "imrac"), on))
    return rows


def _stable_word(d: Mapping[str, Any]) -> str:
    z = d["sampled_max_abs_z_initial"]
    return "—" if z is None else ("unstable" if z > 1.0 else "stable")


def _pct_plain(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.4g} %"


def _gain_claims(
    exp: _Experiment, paper: str, initialised: Sequence[str], on: str
) -> list[dict[str, Any]]:
    rows = []
    for c in initialised:
        for joint in JOINTS:
            d = exp.diag[c][joint]
            rel = {g: x["max_rel_change"] for g, x in d["gains"].items()}
            worst = d["max_rel_gain_change"]
            holds = worst is not None and math.isfinite(worst) and worst < GAIN_CHANGE_REL
            rows.append(
                _claim_row(
                    f"{paper}-initialised-gains-constant"
                    if paper == "2023"
                    else "2019-imrac-gains-constant",
                    joint,
                    f"{on}: {CONTROLLER_LABEL[c]}",
                    holds,
                    _gain_change_text(d),
                    f"largest change {_pct_plain(worst)} of the initial value "
                    f"({'<' if holds else '≥'} {100 * GAIN_CHANGE_REL:g} %)",
                    ours=worst,
                    values={"max_rel_change": rel},
                )
            )
    for joint in JOINTS:
        d = exp.diag["mrac"][joint]
        ref = exp.diag["imrac"][joint]["gains"]
        ratios: dict[str, float | None] = {}
        for g, x in d["gains"].items():
            g_ref = ref[g]["initial"]
            ratios[g] = x["final"] / g_ref if g_ref != 0 and math.isfinite(x["final"]) else None
        from_zero = all(x["initial"] == 0.0 for x in d["gains"].values())
        finite = [v for v in ratios.values() if v is not None]
        worst_ratio = min(finite) if len(finite) == len(ratios) and finite else None
        holds = from_zero and worst_ratio is not None and worst_ratio >= GAIN_CHANGE_REL
        low = [g for g, v in ratios.items() if v is None or v < GAIN_CHANGE_REL]
        rows.append(
            _claim_row(
                f"{paper}-mrac-gains-rise",
                joint,
                on,
                holds,
                _gain_change_text(d),
                (
                    "every gain starts at 0 and ends above "
                    f"{100 * GAIN_CHANGE_REL:g} % of IMRAC's initial value"
                    if holds
                    else (
                        "not all start at 0"
                        if not from_zero
                        else "final value / IMRAC initial value below "
                        f"{100 * GAIN_CHANGE_REL:g} % (or negative, or diverged) for "
                        + ", ".join(f"{g} ({_fmt(ratios[g])})" for g in low)
                    )
                ),
                ours=worst_ratio,
                values={"final_over_imrac_initial": ratios, "from_zero": from_zero},
            )
        )
    return rows


def _claims_2019(exps: Mapping[str, _Experiment]) -> list[dict[str, Any]]:
    rows = []
    for on, st, exp in _sources("2019", exps):
        for joint in JOINTS:
            pairs = {m: [st["imrac"][joint][m], st["mrac"][joint][m]] for m in STAT_METRICS}
            below = [m for m, (a, b) in pairs.items() if _inf(a) < _inf(b)]
            holds = len(below) == len(STAT_METRICS)
            rows.append(
                _claim_row(
                    "2019-imrac-below-mrac",
                    joint,
                    on,
                    holds,
                    "; ".join(f"{m.upper()} {_fmt(a)} vs {_fmt(b)}" for m, (a, b) in pairs.items()),
                    "IMRAC below MRAC in all three"
                    if holds
                    else "IMRAC not below MRAC in "
                    + ", ".join(m.upper() for m in STAT_METRICS if m not in below),
                    values={"imrac_mrac": pairs},
                )
            )
            if DESIGNED in st:
                # The same claim for IMRAC designed by imrac (not the paper's controller).
                pd_ = {m: [st[DESIGNED][joint][m], st["mrac"][joint][m]] for m in STAT_METRICS}
                ok_d = all(_inf(a) < _inf(b) for a, b in pd_.values())
                rows.append(
                    _claim_row(
                        "2019-imrac-below-mrac", joint, f"{on}; {CONTROLLER_LABEL[DESIGNED]}",
                        ok_d,
                        "; ".join(f"{m.upper()} {_fmt(a)} vs {_fmt(b)}"
                                  for m, (a, b) in pd_.items()),
                        "IMRAC designed by imrac below MRAC in all three" if ok_d
                        else "IMRAC designed by imrac not below MRAC in all three",
                        values={"imrac_mrac": pd_},
                    )
                )  # fmt: skip
            ae = {c: st[c][joint]["ae"] for c in ("mrac", "imrac")}
            over = [
                CONTROLLER_LABEL[c] for c, v in ae.items() if v is None or v > PAPER_2019_AE_BOUND
            ]
            worst = max(_inf(v) for v in ae.values())
            rows.append(
                _claim_row(
                    "2019-ae-below-0.05",
                    joint,
                    on,
                    not over,
                    "AE: " + _order_text(ae),
                    "every AE ≤ 0.05" if not over else f"AE above 0.05 for {', '.join(over)}",
                    paper=PAPER_2019_AE_BOUND,
                    ours=worst if math.isfinite(worst) else None,
                    values={"ae": ae},
                )
            )
        if exp is not None:
            rows.extend(_gain_claims(exp, "2019", ("imrac",), on))
    return rows


def _claims_printed() -> list[dict[str, Any]]:
    rows = []
    for c, claim in (
        ("mrac", "printed-mrac-rows-identical"),
        ("imrac", "printed-imrac-rows-identical"),
    ):
        a, b = PAPER_2023_TABLE6[c], PAPER_2019_TABLE3[c]
        same = {
            f"{j} {m.upper()}": [a[j][i], b[j][i]]
            for j in JOINTS
            for i, m in enumerate(STAT_METRICS)
        }
        equal = [k for k, (x, y) in same.items() if x == y]
        holds = len(equal) == len(same)
        differ = [f"{k}: {x} (2023) vs {y} (2019)" for k, (x, y) in same.items() if x != y]
        reason = (
            "all six numbers are identical"
            if holds
            else f"{len(equal)} of 6 identical ({', '.join(equal)}); differ: {'; '.join(differ)}"
        )
        rows.append(
            _claim_row(
                claim,
                "both",
                "printed tables",
                holds,
                "; ".join(f"{k} {x} / {y}" for k, (x, y) in same.items()),
                reason,
                values={"2023_2019": same},
            )
        )
    for name, table in (
        ("printed Table 6", PAPER_2023_TABLE6),
        ("printed Table 3", PAPER_2019_TABLE3),
    ):
        bad = []
        for c, per in table.items():
            for j, (me, ae, rms) in per.items():
                if not (ae <= rms <= me and rms * rms <= ae * me):
                    bad.append(f"{CONTROLLER_LABEL[c]} {j}")
        rows.append(
            _claim_row(
                "printed-statistics-consistent",
                "both",
                name,
                not bad,
                f"{sum(len(p) for p in table.values())} rows checked",
                "every row consistent" if not bad else "inconsistent: " + ", ".join(bad),
            )
        )
    return rows


def _claims_table(paper: str, exps: Mapping[str, _Experiment]) -> Table:
    rows: list[dict[str, Any]] = []
    if paper in ("2023", "all"):
        rows.extend(_claims_2023(exps))
    if paper in ("2019", "all"):
        rows.extend(_claims_2019(exps))
    rows.extend(_claims_printed())
    used = list(dict.fromkeys(r["claim"] for r in rows))
    notes = [
        "Claims: "
        + "; ".join(f"**{k}** ({CLAIMS[k][0]}, {CLAIMS[k][2]}): {CLAIMS[k][1]}" for k in used)
        + ".",
        "A claim is evaluated on the paper's own printed numbers and on each of our runs. "
        "Percentages: 'holds' on the printed table if it rounds to the printed percentage "
        f"(±{100 * CLAIM_PRINTED_BAND:g} points), on ours if within "
        f"±{100 * CLAIM_OURS_BAND:g} points. 'Lower than': a diverged controller counts as "
        f"highest. Gains: 'nearly constant' = max |g(t) − g(0)|/|g(0)| < "
        f"{100 * GAIN_CHANGE_REL:g} % for every gain; 'rise from zero' = start at 0 and end "
        f"above {100 * GAIN_CHANGE_REL:g} % of IMRAC's initial value of the same gain.",
    ]
    return Table(
        "claims",
        "The papers' claims about their experiments, one by one",
        f"{SRC_2019}, §VII; {SRC_2023}, §6",
        None,
        [
            ("claim", "claim"),
            ("joint", "joint"),
            ("evaluated_on", "evaluated on"),
            ("numbers", "numbers"),
            ("verdict", "verdict"),
            ("reason", "reason"),
        ],
        rows,
        notes,
    )


def _finding_2023_gains(runs: Sequence[_Experiment]) -> str:
    """Eq 24 moves K and Λ alike; where the adapted gains end in the 1 kHz loop."""
    same = 0.0
    unstable: list[str] = []
    total = 0
    for e in runs:
        for c, rec in e.result.records.items():
            if "K" not in rec.signals or "Lambda" not in rec.signals:
                continue
            dk = rec.signals["K"][:, 0, :] - rec.signals["K"][0, 0, :]
            dl = rec.signals["Lambda"][:, 0, :] - rec.signals["Lambda"][0, 0, :]
            with np.errstate(invalid="ignore"):
                gap = np.abs(dk - dl)
            if np.all(np.isfinite(gap)):
                same = max(same, float(np.max(gap)))
            for j in JOINTS:
                total += 1
                z1 = e.diag[c][j]["sampled_max_abs_z_final"]
                if z1 is not None and z1 > 1.0:
                    unstable.append(f"{CONTROLLER_LABEL[c]} {j} ({e.label}, {_fmt(z1)})")
    rates = DEFAULT_RATES["amiri2023"]
    equal = len(set(rates)) == 1
    return (
        "**What the 2023 law does to the gains.** Eq 24 updates K and Λ with the same "
        "regressor θm e′"
        + (
            f"; with equal rates σ′ = {_fmt(list(rates))} their changes are identical "
            f"(max |ΔK(t) − ΔΛ(t)| over every run = {_fmt(same)}), so a Z-N Λ0 of a few "
            "hundredths of a second changes by the same amount as K0 — thousands of per cent "
            "— whenever K visibly moves"
            if equal
            else ""
        )
        + f". At the end of the walk {len(unstable)} of {total} adapted gain sets give an "
        "unstable linear 1 kHz loop"
        + (": " + "; ".join(unstable) if unstable else "")
        + ". The papers print no adaptation rates (ours: `DEFAULT_RATES`, chosen so that "
        "MRAC's gains rise visibly within the walk); with smaller rates the initialised "
        "gains would move less and MRAC's would rise less, so the Fig 11 claim's two halves "
        "constrain the rate from opposite sides."
    )


def _findings_walking(exps: Mapping[str, _Experiment]) -> list[str]:
    out: list[str] = []
    nl, lin = exps.get("2023_nonlinear"), exps.get("2023_linear")
    if nl is not None:
        for e in (nl, lin):
            if e is None:
                continue
            st = e.stats
            cells = "; ".join(
                f"{CONTROLLER_LABEL[c]} {_fmt(st[c]['hip']['rms'])} / "
                f"{_fmt(st[c]['knee']['rms'])} (printed {PAPER_2023_TABLE6[c]['hip'][2]} / "
                f"{PAPER_2023_TABLE6[c]['knee'][2]}), saturated "
                f"{100 * e.diag[c]['hip']['saturated_share']:.3g} % / "
                f"{100 * e.diag[c]['knee']['saturated_share']:.3g} %"
                for c in CONTROLLERS_2023
            )
            div = ", ".join(e.result.diverged) or "none"
            out.append(
                f"**2023 Table 6, {e.label}.** RMS hip / knee (rad): {cells}. Diverged: {div}."
            )
        d_i = {j: nl.diag["imrac"][j] for j in JOINTS}
        if any(d["saturated_share"] >= 0.5 for d in d_i.values()):
            lin_sat = (
                ", ".join(
                    f"{j} {100 * lin.diag['imrac'][j]['saturated_share']:.3g} %" for j in JOINTS
                )
                if lin is not None
                else None
            )
            frozen = ", ".join(
                f"{j} {_pct_plain((d.get('frozen') or {}).get('stable_share'))}"
                for j, d in d_i.items()
            )
            out.append(
                "**Why IMRAC does worst here.** IMRAC starts from the printed gains "
                + "; ".join(
                    f"{j} K = {d['gains']['K']['initial']:g}, Λ = "
                    f"{d['gains']['Lambda']['initial']:g}"
                    for j, d in d_i.items()
                )
                + " (PSO hip, GA knee, as the paper chooses after Table 5). As the 1 kHz "
                "discrete PD the motor runs (ZOH, backward-difference derivative with a 2 ms "
                "filter, the one-sample sensor delay) their loops have max |z| = "
                + ", ".join(
                    f"{j} {_fmt(d['sampled_max_abs_z_initial'])} ({_stable_word(d)})"
                    for j, d in d_i.items()
                )
                + " — the finding of the actuator-aware table above (there without the "
                "delay). From the first samples the voltage chatters "
                "between the ±12 V limits: saturated "
                + ", ".join(f"{j} {100 * d['saturated_share']:.3g} %" for j, d in d_i.items())
                + " of the walk"
                + (f" (identified models alone: {lin_sat})" if lin_sat else "")
                + ", so IMRAC's error is that of a bounded limit cycle (RMS "
                + ", ".join(f"{j} {_fmt(nl.stats['imrac'][j]['rms'])}" for j in JOINTS)
                + " rad against the printed "
                + ", ".join(f"{PAPER_2023_TABLE6['imrac'][j][2]}" for j in JOINTS)
                + "). The MIT rule, fed that error, moves the gains further ("
                + "; ".join(f"{j}: {_gain_change_text(d)}" for j, d in d_i.items())
                + "; final-gain max |z| "
                + ", ".join(f"{j} {_fmt(d['sampled_max_abs_z_final'])}" for j, d in d_i.items())
                + "). The ideal continuous loop with the same gains is stable at "
                + frozen
                + " of the 1 s instants (frozen-gain analysis): the instability belongs to "
                "the sampled implementation, which the paper does not describe (no sampling "
                "period or derivative filter is printed)."
                + (
                    " The chattering happens on the identified models too, so it is not caused "
                    "by the virtual exoskeleton's model mismatch."
                    if lin is not None
                    and all(lin.diag["imrac"][j]["saturated_share"] >= 0.5 for j in JOINTS)
                    else ""
                )
            )
        out.append(_finding_2023_gains([e for e in (nl, lin) if e is not None]))
        for e in (nl, lin):
            if e is None:
                continue
            for c in e.result.diverged:
                bad = [j for j in JOINTS if not e.diag[c][j]["stable"]]
                out.append(
                    f"**2023 {CONTROLLER_LABEL.get(c, c)} diverged ({e.label}).** "
                    + "; ".join(f"{j}: {_gain_change_text(e.diag[c][j])}" for j in bad)
                    + ". Eq 24 moves K and Λ with the same regressor θm e′; with σ′ = "
                    f"{_fmt(list(DEFAULT_RATES['amiri2023']))} nothing keeps them positive. "
                    + (
                        "On the identified models alone the same controller stays bounded (RMS "
                        + ", ".join(f"{j} {_fmt(lin.stats[c][j]['rms'])}" for j in bad)
                        + " rad), so this divergence comes from the model mismatch and "
                        "disturbance of the virtual exoskeleton."
                        if e is nl and lin is not None and c not in lin.result.diverged
                        else ""
                    )
                )
    e19 = exps.get("2019_nonlinear")
    if e19 is not None:
        st = e19.stats
        models = preset_family("amiri2019")
        bits = ActuatorChain().pwm_bits or 8
        pwm_step = V_MAX / (2**bits - 1)
        sat19 = max(d["saturated_share"] for per in e19.diag.values() for d in per.values())
        cells = "; ".join(
            f"{CONTROLLER_LABEL[c]} {_fmt(st[c]['hip']['rms'])} / {_fmt(st[c]['knee']['rms'])} "
            f"(printed {PAPER_2019_TABLE3[c]['hip'][2]} / {PAPER_2019_TABLE3[c]['knee'][2]}), "
            f"max |V| {_fmt(e19.diag[c]['hip']['max_abs_voltage_v'])} / "
            f"{_fmt(e19.diag[c]['knee']['max_abs_voltage_v'])} V"
            for c in CONTROLLERS_2019
        )
        out.append(
            f"**2019 Table 3, {e19.label}.** RMS hip / knee (rad): {cells}. The Table 1 "
            "joints have static gains b/a4 = "
            + ", ".join(f"{j} {models[j].b / models[j].a4:.3g} rad/V" for j in JOINTS)
            + ", so this reference needs a fraction of a volt"
            + (
                " and no controller saturates. "
                if sat19 == 0.0
                else f" (largest saturated share {100 * sat19:.3g} %). "
            )
            + f"One step of the {bits}-bit PWM ({V_MAX:g}/{2**bits - 1} = {pwm_step:.3g} V) is "
            "worth "
            + ", ".join(f"{j} {pwm_step * models[j].b / models[j].a4:.3g} rad" for j in JOINTS)
            + " at steady state, so the commands are a handful of PWM steps: quantisation, "
            "not saturation, shapes the 2019 walk on the virtual exoskeleton. IMRAC's "
            "Z-N-initialised PID gains change by at most "
            + ", ".join(
                f"{j} {_pct_plain(e19.diag['imrac'][j]['max_rel_gain_change'])}" for j in JOINTS
            )
            + (
                f" (within {100 * GAIN_CHANGE_REL:g} %, as the paper says)."
                if all(
                    (e19.diag["imrac"][j]["max_rel_gain_change"] or math.inf) < GAIN_CHANGE_REL
                    for j in JOINTS
                )
                else f" (not all within {100 * GAIN_CHANGE_REL:g} %)."
            )
        )
    a, b = PAPER_2023_TABLE6, PAPER_2019_TABLE3
    if a["mrac"] == b["mrac"]:
        same_i = [
            f"{j} {m.upper()}"
            for j in JOINTS
            for i, m in enumerate(STAT_METRICS)
            if a["imrac"][j][i] == b["imrac"][j][i]
        ]
        diff_i = [
            f"{j} {m.upper()} {a['imrac'][j][i]} vs {b['imrac'][j][i]}"
            for j in JOINTS
            for i, m in enumerate(STAT_METRICS)
            if a["imrac"][j][i] != b["imrac"][j][i]
        ]
        out.append(
            "**The printed tables share their numbers.** 2023 Table 6's MRAC row (hip "
            + ", ".join(f"{v:g}" for v in a["mrac"]["hip"])
            + "; knee "
            + ", ".join(f"{v:g}" for v in a["mrac"]["knee"])
            + ") is 2019 Table 3's MRAC row, digit for digit, although the two papers use "
            "different identified joint models (2019 Table 1 vs 2023 Table 2), different "
            "laws (MIT-rule PID vs the PD law of eq 24) and describe different experiments "
            "(2019: a periodic reference; 2023: a subject walking for 78 s). Their "
            "IMRAC rows (Z-N-initialised PID in 2019, GA/PSO-initialised PD in 2023) also "
            f"agree in {', '.join(same_i)}; they differ in {'; '.join(diff_i)} (2023 vs "
            "2019; 0.0328 and 0.0238 are the same digits with 2 and 3 swapped). The 2023 Table 6 "
            "knee row breaks the full order IMRAC < IMRAC-ZN < MRAC: IMRAC-ZN's RMS "
            f"{a['imrac-zn']['knee'][2]} is above MRAC's {a['mrac']['knee'][2]} (the text "
            "itself claims only that IMRAC's RMS is the lowest, which the table bears out). The "
            "printed arithmetic of the '86 % / 78 %' sentence is right: 1 − "
            f"{a['imrac']['hip'][2]}/{a['mrac']['hip'][2]} = "
            f"{_pct_plain(1 - a['imrac']['hip'][2] / a['mrac']['hip'][2])}, 1 − "
            f"{a['imrac']['hip'][2]}/{a['imrac-zn']['hip'][2]} = "
            f"{_pct_plain(1 - a['imrac']['hip'][2] / a['imrac-zn']['hip'][2])}. 2019's 'AE "
            "does not exceed 0.05' holds only for IMRAC: MRAC's printed AEs are "
            f"{b['mrac']['hip'][1]} and {b['mrac']['knee'][1]}."
        )
    return out


# --- output ---------------------------------------------------------------------------------
def check_output_dir(out: Path) -> None:
    """Refuse an output directory that cannot be used, before any work.

    The folder (or its nearest existing ancestor) gets a probe file created and removed
    (:func:`imrac._outputs.check_output_dir`): ``os.access`` says yes to ``/proc`` for root.

    Raises
    ------
    ReproduceError
        If ``out`` exists and is not a directory, or cannot be created or written.
    """
    try:
        _check_output_dir(out, "--out")
    except OutputError as exc:
        raise ReproduceError(str(exc)) from None


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory + rename."""
    atomic_write_text(path, text)


def _preamble(paper: str, seed: int, settings: Sequence[str], wall: float) -> str:
    lines = [
        "# Paper reproduction",
        "",
        f"Generated by `imrac reproduce --paper {paper} --seed {seed}` (imrac {__version__}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, Python "
        f"{platform.python_version()}); computation took {wall:.1f} s.",
        "",
        "Every number in the 'ours' columns is computed by this run; the 'paper' columns are "
        "the printed values, cited by table. Relative difference = (ours − paper)/|paper|. "
        "Verdicts: *agrees* (within the stated tolerance), *differs*, *cannot follow from "
        "the paper's equations* (shown impossible under the paper's own model and "
        "equations; the computation is in the section after the tables), *not printed in "
        "the paper*; the papers' claims about their experiments are checked one by one: "
        "*holds* / *does not hold*, with the reason.",
        "",
        "Settings:",
        "",
    ]
    lines.extend(f"- {s}" for s in settings)
    lines.append(f"- Random seed {seed}: every GA/PSO run uses `numpy.random.default_rng({seed})`.")
    return "\n".join(lines) + "\n"


def _report(
    paper: str,
    seed: int,
    parts: Sequence[_Part],
    figures: Sequence[tuple[str, str]],
    wall: float,
) -> str:
    settings = [s for p in parts for s in p.settings]
    chunks = [_preamble(paper, seed, settings, wall)]
    for p in parts:
        chunks.append("## Tables\n" if p is parts[0] else "")
        chunks.extend(t.markdown() for t in p.tables)
    chunks.append("## Where the paper's numbers cannot follow\n")
    for p in parts:
        if p.findings_heading is None:
            chunks.extend(f + "\n" for f in p.findings)
    for p in parts:
        if p.findings_heading is not None and p.findings:
            chunks.append(f"## {p.findings_heading}\n")
            chunks.extend(f + "\n" for f in p.findings)
    chunks.append("## Figures\n")
    for name, caption in figures:
        chunks.append(f"![{caption}]({name})\n\n*{name}*: {caption}\n")
    return "\n".join(c for c in chunks if c)


def reproduce(
    paper: str,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    saturated_pso: PSOOptions | None = None,
    experiment_duration_s: float | None = None,
    return_experiments: bool = False,
) -> dict[str, Any]:
    """Recompute the papers' tables and figures and write them to ``out``.

    Parameters
    ----------
    paper : {"2019", "2023", "all"}
        Which paper's results to reproduce.
    out : path
        Output directory (created if missing).  ``out/report.md``, ``out/tables.json`` and
        the PNG figures are each written to a temporary name and renamed; the report is
        written last, so it exists only when everything else was written.
    seed : int
        Seed of every GA/PSO run (``numpy.random.default_rng(seed)``, the same as
        ``imrac tune --seed``).
    saturated_pso : PSOOptions, optional
        Swarm of the actuator-aware tuning (default :data:`SATURATED_PSO`, 48 × 12).
    experiment_duration_s : float, optional
        Length of the walking experiments (2023 Table 6, 2019 Table 3); default
        :data:`EXPERIMENT_DURATION_S` (78 s, the 2023 walk), read at call time.  Shorter walks
        are for quick checks (the tests); the report states the duration used.
    return_experiments : bool
        Also return the :class:`~imrac.experiments.GaitResult` of every walking experiment
        under ``"experiments"`` (keys ``"2023_nonlinear"``, ``"2023_linear"``,
        ``"2019_nonlinear"``); not JSON, so off by default.

    Returns
    -------
    dict
        The content of ``tables.json`` plus ``"files"``: the paths written (and
        ``"experiments"`` if asked for).

    Raises
    ------
    ReproduceError
        Unknown ``paper``, negative or non-integer ``seed``, a non-positive experiment
        duration, or an unusable ``out`` (checked before any computation).
    """
    if paper not in PAPERS:
        raise ReproduceError(f"unknown paper {paper!r}; choose from {', '.join(PAPERS)}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ReproduceError(f"seed must be a non-negative integer, got {seed!r}")
    duration = EXPERIMENT_DURATION_S if experiment_duration_s is None else experiment_duration_s
    if (
        isinstance(duration, bool)
        or not isinstance(duration, int | float | np.integer | np.floating)
        or not (math.isfinite(float(duration)) and float(duration) > 0)
    ):
        raise ReproduceError(
            f"experiment duration must be a positive number of seconds, got {duration!r}"
        )
    duration = float(duration)
    target = Path(out)
    check_output_dir(target)
    sat_opts = saturated_pso if saturated_pso is not None else SATURATED_PSO
    t0 = time.perf_counter()
    parts: list[_Part] = []
    exps: dict[str, _Experiment] = {}
    if paper in ("2019", "all"):
        parts.append(_paper2019())
        parts.append(_walking_2019(int(seed), duration, exps))
    if paper in ("2023", "all"):
        parts.append(_paper2023(int(seed), sat_opts))
        parts.append(_walking_2023(int(seed), duration, exps))
    walk = _Part(findings_heading="Walking experiments: what the numbers say")
    walk.tables.append(_claims_table(paper, exps))
    walk.tables.append(_diagnostics_table(list(exps.values())))
    walk.findings.extend(_findings_walking(exps))
    parts.append(walk)
    wall = time.perf_counter() - t0

    data: dict[str, Any] = {
        "meta": {
            "paper": paper,
            "seed": int(seed),
            "imrac_version": __version__,
            "numpy_version": np.__version__,
            "scipy_version": scipy.__version__,
            "python_version": platform.python_version(),
            "compute_wall_time_s": wall,
            "horizon_s": T_END,
            "dt_s": DT,
            "zn_search_step": ZN_STEP,
            "tolerances": {
                "gain": TOL_GAIN,
                "metric": TOL_METRIC,
                "experiment": TOL_EXPERIMENT,
                "gain_change_rel": GAIN_CHANGE_REL,
                "claim_printed_band": CLAIM_PRINTED_BAND,
                "claim_ours_band": CLAIM_OURS_BAND,
            },
            "saturated_pso": dict(sat_opts.__dict__),
            "experiment_duration_s": duration,
            "experiment_wall_time_s": {k: e.wall_s for k, e in exps.items()},
            "verdicts": [AGREES, DIFFERS, CANNOT, NOT_PRINTED, NOT_IN_PAPER, HOLDS, NOT_HOLD],
        },
        "tables": {t.key: t.to_dict() for p in parts for t in p.tables},
        "computations": {k: v for p in parts for k, v in p.computations.items()},
        "histories": {k: v for p in parts for k, v in p.histories.items()},
        "figures": [{"file": f.name, "caption": f.caption} for p in parts for f in p.figures],
    }
    data = json_value(data)
    text_json = json.dumps(data, indent=2, allow_nan=False) + "\n"

    target.mkdir(parents=True, exist_ok=True)
    from .plotting import save_figure

    files: list[str] = []
    for p in parts:
        for f in p.figures:
            files.append(str(save_figure(f.draw(), target / f.name)))
    _write_atomic(target / "tables.json", text_json)
    files.append(str(target / "tables.json"))
    figs = [(f.name, f.caption) for p in parts for f in p.figures]
    _write_atomic(target / "report.md", _report(paper, int(seed), parts, figs, wall))
    files.append(str(target / "report.md"))
    result = dict(data)
    result["files"] = files
    if return_experiments:
        result["experiments"] = {k: e.result for k, e in exps.items()}
    return result


def main_summary(result: Mapping[str, Any]) -> str:
    """Short human summary of a :func:`reproduce` result (verdict counts and files)."""
    counts: dict[str, int] = {}
    for t in result["tables"].values():
        for row in t["rows"]:
            counts[row["verdict"]] = counts.get(row["verdict"], 0) + 1
    lines = [f"reproduced paper {result['meta']['paper']} (seed {result['meta']['seed']})"]
    lines.append("verdicts: " + ", ".join(f"{v}: {n}" for v, n in counts.items()))
    lines.extend(f"wrote {f}" for f in result["files"])
    return "\n".join(lines)
