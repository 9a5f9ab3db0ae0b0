"""Settings of the reproduction: grids, tolerances, verdict words, the walks' controllers."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..defaults import SUPPLY_V
from ..errors import InputError
from ..papers import TABLE2_2019, TABLE3_2023, TABLE4_2023, WALK_DURATION_2023
from ..tuning import PSOOptions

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
]


PAPERS: tuple[str, ...] = ("2019", "2023", "all")
JOINTS: tuple[str, ...] = ("hip", "knee")


# --- the step tests: 2019 Table 2, 2023 Tables 3-5 ------------------------------------------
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
V_MAX = SUPPLY_V  # the papers' 12 V supply (imrac.defaults)

AGREES = "agrees"
DIFFERS = "differs"
CANNOT = "cannot follow from the paper's equations"
NOT_PRINTED = "not printed in the paper"
NOT_IN_PAPER = "not in the paper"

METHOD_LABEL = {"ga": "GA", "pso": "PSO", "zn": "Z-N"}


class ReproduceError(InputError):
    """Settings that cannot be used (unknown paper, output path that is a file, bad seed)."""


def printed_gains(plant: str, tag: str) -> dict[str, float]:
    """Printed gains of the preset ``plant`` from the table of ``tag`` (Z-N, GA, PSO)."""
    family, joint = plant.split(":")
    table = {
        ("amiri2019", "Z-N"): TABLE2_2019,
        ("amiri2023", "GA"): TABLE3_2023,
        ("amiri2023", "PSO"): TABLE4_2023,
    }[(family, tag)]
    return dict(table[joint])


# --- walking experiments: 2023 Table 6, 2019 Table 3, the papers' claims ---------------------
# Default of reproduce(experiment_duration_s=...): the 2023 walk, "walk forward for 78 s" (§6);
# 2019 prints no duration.
EXPERIMENT_DURATION_S = WALK_DURATION_2023.value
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
# loop that runs; see ``imrac design``), which runs beside them as "imrac-designed".
RUN_2023: tuple[str, ...] = ("mrac", "imrac-zn", "imrac-paper", "imrac")
RUN_2019: tuple[str, ...] = ("mrac", "imrac-paper", "imrac")
# The papers' rows, by the report's names.
CONTROLLERS_2023: tuple[str, ...] = ("mrac", "imrac-zn", "imrac")
CONTROLLERS_2019: tuple[str, ...] = ("mrac", "imrac")
