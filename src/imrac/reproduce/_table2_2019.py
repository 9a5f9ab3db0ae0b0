"""2019 Table 2: the Z-N PID gains, the ultimate point they imply and their consistency
with eqs 30-32 (Algorithm 1 and Routh-Hurwitz on the Table 1 plants); Fig 6."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ..control import make_controller
from ..papers import SRC_2019
from ..plants import get_preset
from ..sim import StepResponse, step_response
from ..stability import ultimate_gain
from ..tuning import tune, zn_pid_gains
from ._report import Figure, Part, Table, compare, gain_text, step_panels_figure
from ._settings import CANNOT, DIFFERS, DT, JOINTS, T_END, TOL_GAIN, ZN_STEP, printed_gains

__all__ = ["part_table2_2019"]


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


def part_table2_2019() -> Part:
    part = Part()
    gains_rows: list[dict[str, Any]] = []
    ult_rows: list[dict[str, Any]] = []
    cons_rows: list[dict[str, Any]] = []
    panels: list[tuple[str, StepResponse, list[str]]] = []
    comp: dict[str, Any] = {}
    for joint in JOINTS:
        name = f"amiri2019:{joint}"
        plant = get_preset(name)
        printed = printed_gains(name, "Z-N")
        res = tune(plant, "zn", controller="pid", t_end=T_END, dt=DT, zn_step=ZN_STEP)
        kcr_s, tu_s = float(res.extra["kcr"]), float(res.extra["tu_s"])
        ug = ultimate_gain(plant.num, plant.den)
        kcr_a, tu_a, wu = float(ug.gain), float(ug.period_s), float(ug.omega_rad_s)
        ours = {"search": res.gains, "analytic": zn_pid_gains(kcr_a, tu_a)}
        for g in ("Kp", "Ki", "Kd"):
            for how, label in (("search", "Algorithm 1 search"), ("analytic", "analytic Ku, Tu")):
                row: dict[str, Any] = {"joint": joint, "gain": g, "ours_from": label}
                row.update(compare(printed[g], ours[how][g], TOL_GAIN))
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
            row.update(compare(val, val_pred, TOL_GAIN))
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
            row.update(compare(implied, an, TOL_GAIN))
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
                    "printed, 2019 Table 2: " + gain_text(printed),
                    "ours, Algorithm 1 search: " + gain_text(res.gains),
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
        Figure(
            "fig6_2019_zn_step_responses.png",
            "2019 Fig 6 equivalent: unit-step responses of the 2019 plants under the printed "
            "Table 2 PID gains and under our Z-N gains (ideal continuous loop, 2 s).",
            lambda: step_panels_figure(panels, xlim=(0.0, 1.0)),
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
