"""Not in the 2023 paper: every gain set on the ±12 V sampled 1 kHz loop, and whether the
ITAE of Tables 3-4 has an interior optimum (the search-box boundary probe)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..control import PD
from ..papers import SRC_2023
from ..plants import as_plant_batch
from ..sim import ZOHPlant, sampled_loop_radius
from ..tuning import PSOOptions, StepObjective
from ._report import Table
from ._settings import DT, NOT_IN_PAPER, T_END, V_MAX
from ._tables_2023 import Joint2023

__all__ = ["actuator_table", "boundary_probe"]


def boundary_probe(joints: Sequence[Joint2023]) -> dict[str, Any]:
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
        radius = sampled_loop_radius(zplant, PD(cand[:, 0], cand[:, 1], dt=DT, u_max=None)).reshape(
            len(k_grid), lam_grid.size
        )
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


def actuator_table(
    joints: Sequence[Joint2023], sat_options: PSOOptions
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
        radius = sampled_loop_radius(zplant, PD(x[:, 0], x[:, 1], dt=DT, u_max=None))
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
