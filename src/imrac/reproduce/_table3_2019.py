"""2019 Table 3: ME, AE, RMS of MRAC and IMRAC on a periodic reference, on the virtual
exoskeleton; Figs 10-12."""

from __future__ import annotations

from ..experiments import DEFAULT_RATES
from ..papers import SRC_2019, TABLE3_2019, WALK_DURATION_2023
from ._report import Part, fmt
from ._settings import DT
from ._walks import (
    Experiment,
    experiment_summary,
    fmt_gains,
    run_experiment,
    stats_table,
    walking_figures,
)

__all__ = ["part_table3_2019"]


def part_table3_2019(seed: int, duration_s: float, exps: dict[str, Experiment]) -> Part:
    part = Part()
    nl = run_experiment("2019", "nonlinear", duration_s, seed)
    exps[nl.key] = nl
    part.tables.append(
        stats_table(
            "2019_table3",
            "2019 Table 3: ME, AE, RMS per joint, virtual exoskeleton",
            f"{SRC_2019}, Table 3 (§VII)",
            nl,
            TABLE3_2019,
        )
    )
    part.computations["experiments_2019"] = {nl.key: experiment_summary(nl)}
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
            if duration_s == WALK_DURATION_2023.value
            else f"{duration_s:g} s (shortened from the 2023 walk's "
            f"{WALK_DURATION_2023.value:g} s). "
        )
        + f"Initial gains {fmt_gains(nl.result.initial_gains)}; adaptation rates γ = "
        f"{fmt(list(DEFAULT_RATES['amiri2019']))} (Kp, Ki, Kd; not printed). Run time "
        f"{nl.wall_s:.1f} s."
    )
    part.figures.extend(
        walking_figures(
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
