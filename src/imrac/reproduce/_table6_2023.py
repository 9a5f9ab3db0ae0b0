"""2023 Table 6: ME, AE, RMS of the 78 s walk (MRAC, IMRAC-ZN, IMRAC), on the virtual
exoskeleton and on the identified models alone; Figs 8-11."""

from __future__ import annotations

from ..experiments import DEFAULT_RATES
from ..papers import SRC_2023, TABLE6_2023
from ._report import Part, fmt
from ._settings import CONTROLLER_LABEL, DESIGNED, DT, V_MAX
from ._walks import (
    Experiment,
    experiment_summary,
    fmt_gains,
    run_experiment,
    stats_table,
    walking_figures,
)

__all__ = ["part_table6_2023"]


def part_table6_2023(seed: int, duration_s: float, exps: dict[str, Experiment]) -> Part:
    part = Part()
    nl = run_experiment("2023", "nonlinear", duration_s, seed)
    lin = run_experiment("2023", "linear", duration_s, seed)
    exps[nl.key], exps[lin.key] = nl, lin
    src = f"{SRC_2023}, Table 6 (78 s walk, §6)"
    part.tables.append(
        stats_table(
            "2023_table6_nonlinear",
            "2023 Table 6: ME, AE, RMS per joint, virtual exoskeleton",
            src,
            nl,
            TABLE6_2023,
            lin,
        )
    )
    part.tables.append(
        stats_table(
            "2023_table6_linear",
            "2023 Table 6: ME, AE, RMS per joint, identified models alone",
            src,
            lin,
            TABLE6_2023,
            nl,
        )
    )
    part.computations["experiments_2023"] = {e.key: experiment_summary(e) for e in (nl, lin)}
    ref = nl.result.reference.description
    part.settings.append(
        f"2023 Table 6 walk: `run_gait_experiment` (family amiri2023; MRAC, IMRAC-ZN, IMRAC), "
        f"{duration_s:g} s at {DT * 1e3:g} ms, reference: {ref}; initial gains "
        f"{fmt_gains(nl.result.initial_gains)}; adaptation rates σ′ = "
        f"{fmt(list(DEFAULT_RATES['amiri2023']))} per joint (the paper prints none). Run twice: "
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
        walking_figures(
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
