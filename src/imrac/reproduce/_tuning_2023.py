"""The 2023 tuning part: GA, PSO and Z-N on the Table 2 joints (and the actuator-aware PSO),
their step responses, Tables 3-5 and the actuator-aware table, Figs 2, 4 and 6."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control import make_controller
from ..metrics import first_reach_time
from ..papers import FINAL_OBJECTIVE_2023
from ..plants import ActuatorChain, get_preset
from ..sim import StepResponse, step_response
from ..tuning import PSOOptions, StepObjective, tune
from ._actuator_2023 import actuator_table, boundary_probe
from ._findings_2023 import findings_2023
from ._report import Figure, Part, step_panels_figure, subset
from ._settings import (
    DT,
    FINE_DT,
    FINE_T_END,
    JOINTS,
    METHOD_LABEL,
    T_END,
    V_MAX,
    ZN_STEP,
    printed_gains,
)
from ._tables_2023 import (
    Joint2023,
    convergence_table,
    objective_table,
    table5,
    table5_floor,
    tables_3_4,
)

__all__ = ["part_tuning_2023"]


def part_tuning_2023(seed: int, sat_options: PSOOptions) -> Part:
    part = Part()
    joints: list[Joint2023] = []
    for joint in JOINTS:
        name = f"amiri2023:{joint}"
        plant = get_preset(name)
        printed = {"ga": printed_gains(name, "GA"), "pso": printed_gains(name, "PSO")}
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
            Joint2023(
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

    part.tables.extend(tables_3_4(joints))
    obj_table, obj_comp = objective_table(joints, responses)
    part.tables.append(obj_table)
    part.tables.append(convergence_table(joints))
    part.tables.append(table5(joints, responses, fine))
    act_table, act_comp = actuator_table(joints, sat_options)
    part.tables.append(act_table)
    part.computations["2023_objective"] = obj_comp
    part.computations["2023_boundary"] = boundary_probe(joints)
    part.computations["2023_actuator"] = act_comp
    part.computations["2023_table5_floor"] = table5_floor(joints, responses)
    part.computations["2023_closed_loop_poles"] = {
        j.joint: {
            m: [[float(z.real), float(z.imag)] for z in responses[j.joint].poles[i]]
            for i, m in enumerate(("ga", "pso"))
        }
        for j in joints
    }
    part.computations["2023_first_reach"] = {
        j.joint: {
            m: first_reach_time(
                fine[j.joint].time, fine[j.joint].outputs[i], float(fine[j.joint].final_value[i])
            )
            for i, m in enumerate(("ga", "pso"))
        }
        for j in joints
    }
    part.computations["2023_rise"] = {
        j.joint: {
            m: float(fine[j.joint].info().rise_time_s[i]) for i, m in enumerate(("ga", "pso"))
        }
        for j in joints
    }
    part.findings.extend(findings_2023(part.computations, joints, act_table.rows))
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
        from ..plotting import new_figure, plot_history

        fig, axes = new_figure(1, 2)
        for ax, j in zip(axes[0], joints, strict=True):
            plot_history(ax, j.tuned[method].history, f"ours, {METHOD_LABEL[method]} (seed {seed})")
            paper_v = FINAL_OBJECTIVE_2023[(j.joint, method)]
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
                (f"amiri2023:{j.joint}: printed gains", subset(r, [0, 1]), labels[j.joint][:2])
            )
        for j in joints:
            r = responses[j.joint]
            panels.append((f"amiri2023:{j.joint}: ours", subset(r, [2, 3, 4]), labels[j.joint][2:]))
        return step_panels_figure(panels, xlim=None)

    def fig_actuator() -> Any:
        from ..plotting import new_figure, plot_history, plot_step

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
            Figure(
                "fig2_ga_convergence.png",
                "2023 Fig 2 equivalent: best ITAE per GA generation (ours), with the paper's "
                "reported final value and the ITAE of the printed Table 3 gains.",
                lambda: fig_convergence("ga"),
            ),
            Figure(
                "fig4_pso_convergence.png",
                "2023 Fig 4 equivalent: best ITAE per PSO iteration (ours), with the paper's "
                "reported final value and the ITAE of the printed Table 4 gains.",
                lambda: fig_convergence("pso"),
            ),
            Figure(
                "fig6_step_responses.png",
                "2023 Fig 6 equivalent: unit-step responses (ideal continuous loop, 10 s) "
                "with the printed GA/PSO gains (top) and with our GA, PSO and Z-N gains "
                "(bottom).",
                fig_steps,
            ),
            Figure(
                "actuator_aware_pso.png",
                "Actuator-aware tuning: PSO convergence on the ±12 V sampled loop (top) and "
                "the sampled ±12 V step responses of the printed gains and of ours (bottom).",
                fig_actuator,
            ),
        ]
    )
    return part
