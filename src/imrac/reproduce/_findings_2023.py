"""Why the 2023 tuning numbers (objective values, Table 5) cannot follow: the worked text."""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

from ..papers import TABLE5_2023
from ._report import fmt
from ._settings import METHOD_LABEL, V_MAX
from ._tables_2023 import Joint2023

__all__ = ["findings_2023"]


def findings_2023(
    comp: Mapping[str, Any], joints: Sequence[Joint2023], act: Sequence[Mapping[str, Any]]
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
            f"{fmt(j.tuned['ga'].extra.get('at_bound'))}, our PSO at "
            f"{fmt(j.tuned['pso'].extra.get('at_bound'))}: "
            f"the objective has no minimiser inside any box; ITAE → 0 only as K → ∞. "
            f"Actuator-aware (±12 V sampled loop) PSO: K = {st['gains']['K']:.4g}, "
            f"Λ = {st['gains']['Lambda']:.4g} s, ITAE {st['itae']:.4g}, on bound: "
            f"{fmt(st['at_bound'])}; best over a Λ grid (12 values, 0.005-0.5 s): {ss}: "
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
                f"{TABLE5_2023[(j.joint, method)][1]} s"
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
            f"{k.split('_')[0]} {METHOD_LABEL[k.split('_')[1]]}: {fmt(v['horizons_s'])} s"
            for k, v in fl.items()
        )
        + ". No single horizon reproduces all four, so the AE rows are 'differs' (not "
        "'cannot follow'): each is reachable with some horizon, but not with one."
    )
    return out
