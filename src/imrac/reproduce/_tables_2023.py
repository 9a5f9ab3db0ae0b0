"""2023 Tables 3-5: GA and PSO gains (Tables 3, 4), the final objective values and
iterations to converge (Figs 2 and 4), AE and rise time of the step responses (Table 5)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control import PD
from ..metrics import ae_horizons, first_reach_time, itae_horizon, trapezoid_weights
from ..papers import CONVERGENCE_ITERATIONS_2023, FINAL_OBJECTIVE_2023, SRC_2023, TABLE5_2023
from ..plants import JointModel
from ..sim import StepResponse, step_response
from ..tuning import TuningResult
from ._report import Table, compare, fmt, rel_diff
from ._settings import (
    CANNOT,
    CONVERGED_REL,
    DIFFERS,
    FINE_T_END,
    METHOD_LABEL,
    NOT_PRINTED,
    T_END,
    TOL_GAIN,
    TOL_METRIC,
)

FloatArray = NDArray[np.float64]

__all__ = [
    "Joint2023",
    "convergence_table",
    "objective_table",
    "table5",
    "table5_floor",
    "tables_3_4",
]


@dataclass
class Joint2023:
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
    """Horizon T* (s) at which the ITAE of ``gains`` first reaches ``target`` (10 µs grid)."""
    resp = step_response(plant, PD(gains["K"], gains["Lambda"]), t_end=0.1, dt=1e-5)
    return itae_horizon(resp.time, 1.0 - resp.outputs[0], target)


def _converged_at(history: FloatArray) -> int:
    """First iteration whose best objective is within :data:`CONVERGED_REL` of the final."""
    h = np.asarray(history, dtype=float)
    final = float(h[-1])
    return int(np.flatnonzero(h <= final + CONVERGED_REL * abs(final))[0])


def tables_3_4(joints: Sequence[Joint2023]) -> list[Table]:
    out = []
    for method, num in (("ga", 3), ("pso", 4)):
        rows = []
        for j in joints:
            res = j.tuned[method]
            at = res.extra.get("at_bound") or []
            for g in ("K", "Lambda"):
                row: dict[str, Any] = {"joint": j.joint, "gain": g}
                row.update(compare(j.printed[method][g], res.gains[g], TOL_GAIN))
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


def objective_table(
    joints: Sequence[Joint2023], responses: Mapping[str, StepResponse]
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
            paper_v = FINAL_OBJECTIVE_2023[(j.joint, method)]
            e_ss = _e_ss(j.plant, g["K"])
            steady = e_ss * horizon_sq_half
            transient = float(tw @ np.abs(r.outputs[i] - r.final_value[i]))
            itae = j.printed_itae[method]
            e_needed = paper_v / horizon_sq_half
            k_needed = j.plant.a4 * (1.0 / e_needed - 1.0) / j.plant.b
            t_star = _horizon_for(j.plant, g, paper_v)
            row: dict[str, Any] = {"joint": j.joint, "method": METHOD_LABEL[method]}
            row.update(compare(paper_v, itae, TOL_METRIC))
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


def convergence_table(joints: Sequence[Joint2023]) -> Table:
    rows = []
    for j in joints:
        for method in ("ga", "pso"):
            res = j.tuned[method]
            row: dict[str, Any] = {"joint": j.joint, "method": METHOD_LABEL[method]}
            row.update(
                compare(
                    float(CONVERGENCE_ITERATIONS_2023[(j.joint, method)]),
                    float(_converged_at(res.history)),
                    TOL_METRIC,
                )
            )
            row.update(
                iterations_run=len(res.history) - 1,
                final_objective=res.objective,
                paper_final_objective=FINAL_OBJECTIVE_2023[(j.joint, method)],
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


def table5(
    joints: Sequence[Joint2023],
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
            paper_ae, paper_rise = TABLE5_2023[(j.joint, method)]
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
                row.update(compare(paper_v, per[i_printed][key], TOL_METRIC))
                if key == "rise_time_s":
                    row["ours_1ms_grid"] = per[i_printed]["rise_time_1ms_s"]
                if method != "zn" and key == "ae":
                    r = responses[j.joint]
                    e_ss = _e_ss(j.plant, j.printed[method]["K"])
                    floor = e_ss - float(
                        np.mean(np.abs(r.outputs[i_printed] - r.final_value[i_printed]))
                    )
                    row["ae_floor"] = floor
                    row["horizons_matching_paper_s"] = ae_horizons(
                        r.time, 1.0 - r.outputs[i_printed], paper_v
                    )
                    if row["verdict"] == DIFFERS:
                        row["reason"] = (
                            f"over 10 s AE ≥ e_ss − mean|y − y_ss| = {floor:.4g} "
                            f"(e_ss = a4/(a4 + K b) = {e_ss:.4g}); the running mean of |e| "
                            f"equals the printed {paper_v} only at T = "
                            f"{fmt(row['horizons_matching_paper_s'])} s"
                        )
                if method != "zn" and key == "rise_time_s":
                    r = fine[j.joint]
                    t100 = first_reach_time(
                        r.time, r.outputs[i_printed], float(r.final_value[i_printed])
                    )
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


def table5_floor(
    joints: Sequence[Joint2023], responses: Mapping[str, StepResponse]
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
                "ae_paper": TABLE5_2023[(j.joint, method)][0],
                "horizons_s": ae_horizons(
                    r.time, 1.0 - r.outputs[i], TABLE5_2023[(j.joint, method)][0]
                ),
            }
    return out
