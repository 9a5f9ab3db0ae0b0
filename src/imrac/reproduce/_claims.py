"""The papers' claims about their experiments (2019 §VII, 2023 §6), evaluated one by one on
the printed tables and on each of our walks."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from ..papers import (
    AE_BOUND_2019,
    HIP_RMS_REDUCTION_2023,
    SRC_2019,
    SRC_2023,
    TABLE3_2019,
    TABLE6_2023,
)
from ._report import Table, fmt, pct_plain, rel_diff
from ._settings import (
    CLAIM_OURS_BAND,
    CLAIM_PRINTED_BAND,
    CONTROLLER_LABEL,
    DESIGNED,
    GAIN_CHANGE_REL,
    HOLDS,
    JOINTS,
    NOT_HOLD,
    STAT_METRICS,
)
from ._walks import Experiment, Stats, gain_change_text

__all__ = ["claims_table"]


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


def _printed_stats(table: Mapping[str, Mapping[str, tuple[float, float, float]]]) -> Stats:
    return {
        c: {j: dict(zip(STAT_METRICS, v, strict=True)) for j, v in per.items()}
        for c, per in table.items()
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
    paper: str, exps: Mapping[str, Experiment]
) -> list[tuple[str, Stats, Experiment | None]]:
    printed = TABLE6_2023 if paper == "2023" else TABLE3_2019
    name = "printed Table 6" if paper == "2023" else "printed Table 3"
    out: list[tuple[str, Stats, Experiment | None]] = [(name, _printed_stats(printed), None)]
    for truth in ("nonlinear", "linear"):
        e = exps.get(f"{paper}_{truth}")
        if e is not None:
            out.append((f"ours, {e.label}", e.stats, e))
    return out


def _order_text(vals: Mapping[str, float | None]) -> str:
    return ", ".join(f"{CONTROLLER_LABEL[c]} {fmt(v)}" for c, v in vals.items())


def _claims_2023(exps: Mapping[str, Experiment]) -> list[dict[str, Any]]:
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
                    fails.append(f"IMRAC {fmt(r_i)} ≥ IMRAC-ZN {fmt(r_z)}")
                if not _inf(r_z) < _inf(r_m):
                    fails.append(f"IMRAC-ZN {fmt(r_z)} ≥ MRAC {fmt(r_m)}")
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
            claimed = HIP_RMS_REDUCTION_2023[other]
            rounds = ": the printed percentage rounds it" if exp is None else ""
            holds = red is not None and abs(red - claimed) <= band
            rows.append(
                _claim_row(
                    claim,
                    "hip",
                    on,
                    holds,
                    f"1 − {fmt(r_i)}/{fmt(r_o)} = {pct_plain(red)}",
                    (
                        f"{pct_plain(red)} vs the claimed {100 * claimed:g} % (band ±"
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


def _gain_claims(
    exp: Experiment, paper: str, initialised: Sequence[str], on: str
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
                    gain_change_text(d),
                    f"largest change {pct_plain(worst)} of the initial value "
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
                gain_change_text(d),
                (
                    "every gain starts at 0 and ends above "
                    f"{100 * GAIN_CHANGE_REL:g} % of IMRAC's initial value"
                    if holds
                    else (
                        "not all start at 0"
                        if not from_zero
                        else "final value / IMRAC initial value below "
                        f"{100 * GAIN_CHANGE_REL:g} % (or negative, or diverged) for "
                        + ", ".join(f"{g} ({fmt(ratios[g])})" for g in low)
                    )
                ),
                ours=worst_ratio,
                values={"final_over_imrac_initial": ratios, "from_zero": from_zero},
            )
        )
    return rows


def _claims_2019(exps: Mapping[str, Experiment]) -> list[dict[str, Any]]:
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
                    "; ".join(f"{m.upper()} {fmt(a)} vs {fmt(b)}" for m, (a, b) in pairs.items()),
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
                        "; ".join(f"{m.upper()} {fmt(a)} vs {fmt(b)}"
                                  for m, (a, b) in pd_.items()),
                        "IMRAC designed by imrac below MRAC in all three" if ok_d
                        else "IMRAC designed by imrac not below MRAC in all three",
                        values={"imrac_mrac": pd_},
                    )
                )  # fmt: skip
            ae = {c: st[c][joint]["ae"] for c in ("mrac", "imrac")}
            over = [
                CONTROLLER_LABEL[c] for c, v in ae.items() if v is None or v > AE_BOUND_2019.value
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
                    paper=AE_BOUND_2019.value,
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
        a, b = TABLE6_2023[c], TABLE3_2019[c]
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
        ("printed Table 6", TABLE6_2023),
        ("printed Table 3", TABLE3_2019),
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


def claims_table(paper: str, exps: Mapping[str, Experiment]) -> Table:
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
