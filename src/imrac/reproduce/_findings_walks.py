"""What the walking numbers say (2023 Table 6, 2019 Table 3, the printed tables): the
worked text."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..experiments import DEFAULT_RATES
from ..papers import TABLE3_2019, TABLE6_2023
from ..plants import ActuatorChain, preset_family
from ._report import fmt, pct_plain
from ._settings import (
    CONTROLLER_LABEL,
    CONTROLLERS_2019,
    CONTROLLERS_2023,
    GAIN_CHANGE_REL,
    JOINTS,
    STAT_METRICS,
    V_MAX,
)
from ._walks import Experiment, gain_change_text

__all__ = ["findings_walking"]


def _stable_word(d: Mapping[str, Any]) -> str:
    z = d["sampled_max_abs_z_initial"]
    return "—" if z is None else ("unstable" if z > 1.0 else "stable")


def _finding_2023_gains(runs: Sequence[Experiment]) -> str:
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
                    unstable.append(f"{CONTROLLER_LABEL[c]} {j} ({e.label}, {fmt(z1)})")
    rates = DEFAULT_RATES["amiri2023"]
    equal = len(set(rates)) == 1
    return (
        "**What the 2023 law does to the gains.** Eq 24 updates K and Λ with the same "
        "regressor θm e′"
        + (
            f"; with equal rates σ′ = {fmt(list(rates))} their changes are identical "
            f"(max |ΔK(t) − ΔΛ(t)| over every run = {fmt(same)}), so a Z-N Λ0 of a few "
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


def findings_walking(exps: Mapping[str, Experiment]) -> list[str]:
    out: list[str] = []
    nl, lin = exps.get("2023_nonlinear"), exps.get("2023_linear")
    if nl is not None:
        for e in (nl, lin):
            if e is None:
                continue
            st = e.stats
            cells = "; ".join(
                f"{CONTROLLER_LABEL[c]} {fmt(st[c]['hip']['rms'])} / "
                f"{fmt(st[c]['knee']['rms'])} (printed {TABLE6_2023[c]['hip'][2]} / "
                f"{TABLE6_2023[c]['knee'][2]}), saturated "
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
                f"{j} {pct_plain((d.get('frozen') or {}).get('stable_share'))}"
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
                    f"{j} {fmt(d['sampled_max_abs_z_initial'])} ({_stable_word(d)})"
                    for j, d in d_i.items()
                )
                + " — the finding of the actuator-aware table above (there without the "
                "delay). From the first samples the voltage chatters "
                "between the ±12 V limits: saturated "
                + ", ".join(f"{j} {100 * d['saturated_share']:.3g} %" for j, d in d_i.items())
                + " of the walk"
                + (f" (identified models alone: {lin_sat})" if lin_sat else "")
                + ", so IMRAC's error is that of a bounded limit cycle (RMS "
                + ", ".join(f"{j} {fmt(nl.stats['imrac'][j]['rms'])}" for j in JOINTS)
                + " rad against the printed "
                + ", ".join(f"{TABLE6_2023['imrac'][j][2]}" for j in JOINTS)
                + "). The MIT rule, fed that error, moves the gains further ("
                + "; ".join(f"{j}: {gain_change_text(d)}" for j, d in d_i.items())
                + "; final-gain max |z| "
                + ", ".join(f"{j} {fmt(d['sampled_max_abs_z_final'])}" for j, d in d_i.items())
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
                    + "; ".join(f"{j}: {gain_change_text(e.diag[c][j])}" for j in bad)
                    + ". Eq 24 moves K and Λ with the same regressor θm e′; with σ′ = "
                    f"{fmt(list(DEFAULT_RATES['amiri2023']))} nothing keeps them positive. "
                    + (
                        "On the identified models alone the same controller stays bounded (RMS "
                        + ", ".join(f"{j} {fmt(lin.stats[c][j]['rms'])}" for j in bad)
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
            f"{CONTROLLER_LABEL[c]} {fmt(st[c]['hip']['rms'])} / {fmt(st[c]['knee']['rms'])} "
            f"(printed {TABLE3_2019[c]['hip'][2]} / {TABLE3_2019[c]['knee'][2]}), "
            f"max |V| {fmt(e19.diag[c]['hip']['max_abs_voltage_v'])} / "
            f"{fmt(e19.diag[c]['knee']['max_abs_voltage_v'])} V"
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
                f"{j} {pct_plain(e19.diag['imrac'][j]['max_rel_gain_change'])}" for j in JOINTS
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
    a, b = TABLE6_2023, TABLE3_2019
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
            f"{pct_plain(1 - a['imrac']['hip'][2] / a['mrac']['hip'][2])}, 1 − "
            f"{a['imrac']['hip'][2]}/{a['imrac-zn']['hip'][2]} = "
            f"{pct_plain(1 - a['imrac']['hip'][2] / a['imrac-zn']['hip'][2])}. 2019's 'AE "
            "does not exceed 0.05' holds only for IMRAC: MRAC's printed AEs are "
            f"{b['mrac']['hip'][1]} and {b['mrac']['knee'][1]}."
        )
    return out
