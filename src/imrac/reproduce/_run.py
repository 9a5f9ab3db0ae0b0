""":func:`reproduce`: every part computed, then ``tables.json``, the figures and ``report.md``."""

from __future__ import annotations

import importlib
import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from .. import __version__
from ..metrics import json_value
from ..tuning import PSOOptions
from ._claims import claims_table
from ._findings_walks import findings_walking
from ._report import Part, check_output_dir, render_report, write_atomic
from ._settings import (
    AGREES,
    CANNOT,
    CLAIM_OURS_BAND,
    CLAIM_PRINTED_BAND,
    DIFFERS,
    DT,
    GAIN_CHANGE_REL,
    HOLDS,
    NOT_HOLD,
    NOT_IN_PAPER,
    NOT_PRINTED,
    PAPERS,
    SATURATED_PSO,
    T_END,
    TOL_EXPERIMENT,
    TOL_GAIN,
    TOL_METRIC,
    ZN_STEP,
    ReproduceError,
)
from ._table2_2019 import part_table2_2019
from ._table3_2019 import part_table3_2019
from ._table6_2023 import part_table6_2023
from ._tuning_2023 import part_tuning_2023
from ._walks import Experiment, diagnostics_table

__all__ = ["reproduce"]


def reproduce(
    paper: str,
    out: str | os.PathLike[str],
    *,
    seed: int = 0,
    saturated_pso: PSOOptions | None = None,
    experiment_duration_s: float | None = None,
    return_experiments: bool = False,
) -> dict[str, Any]:
    """Recompute the papers' tables and figures and write them to ``out``.

    Parameters
    ----------
    paper : {"2019", "2023", "all"}
        Which paper's results to reproduce.
    out : path
        Output directory (created if missing).  ``out/report.md``, ``out/tables.json`` and
        the PNG figures are each written to a temporary name and renamed; the report is
        written last, so it exists only when everything else was written.
    seed : int
        Seed of every GA/PSO run (``numpy.random.default_rng(seed)``, the same as
        ``imrac tune --seed``).
    saturated_pso : PSOOptions, optional
        Swarm of the actuator-aware tuning (default :data:`SATURATED_PSO`, 48 × 12).
    experiment_duration_s : float, optional
        Length of the walking experiments (2023 Table 6, 2019 Table 3); default
        :data:`EXPERIMENT_DURATION_S` (78 s, the 2023 walk), read at call time.  Shorter walks
        are for quick checks (the tests); the report states the duration used.
    return_experiments : bool
        Also return the :class:`~imrac.experiments.GaitResult` of every walking experiment
        under ``"experiments"`` (keys ``"2023_nonlinear"``, ``"2023_linear"``,
        ``"2019_nonlinear"``); not JSON, so off by default.

    Returns
    -------
    dict
        The content of ``tables.json`` plus ``"files"``: the paths written (and
        ``"experiments"`` if asked for).

    Raises
    ------
    ReproduceError
        Unknown ``paper``, negative or non-integer ``seed``, a non-positive experiment
        duration, or an unusable ``out`` (checked before any computation).
    """
    if paper not in PAPERS:
        raise ReproduceError(f"unknown paper {paper!r}; choose from {', '.join(PAPERS)}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ReproduceError(f"seed must be a non-negative integer, got {seed!r}")
    # The default is read at call time from the package, ``imrac.reproduce``, where it is
    # public (and where a quick check sets it).
    package = importlib.import_module(__name__.rpartition(".")[0])
    default = package.EXPERIMENT_DURATION_S
    duration = default if experiment_duration_s is None else experiment_duration_s
    if (
        isinstance(duration, bool)
        or not isinstance(duration, int | float | np.integer | np.floating)
        or not (math.isfinite(float(duration)) and float(duration) > 0)
    ):
        raise ReproduceError(
            f"experiment duration must be a positive number of seconds, got {duration!r}"
        )
    duration = float(duration)
    target = Path(out)
    check_output_dir(target)
    sat_opts = saturated_pso if saturated_pso is not None else SATURATED_PSO
    t0 = time.perf_counter()
    parts: list[Part] = []
    exps: dict[str, Experiment] = {}
    if paper in ("2019", "all"):
        parts.append(part_table2_2019())
        parts.append(part_table3_2019(int(seed), duration, exps))
    if paper in ("2023", "all"):
        parts.append(part_tuning_2023(int(seed), sat_opts))
        parts.append(part_table6_2023(int(seed), duration, exps))
    walk = Part(findings_heading="Walking experiments: what the numbers say")
    walk.tables.append(claims_table(paper, exps))
    walk.tables.append(diagnostics_table(list(exps.values())))
    walk.findings.extend(findings_walking(exps))
    parts.append(walk)
    wall = time.perf_counter() - t0

    data: dict[str, Any] = {
        "meta": {
            "paper": paper,
            "seed": int(seed),
            "imrac_version": __version__,
            "numpy_version": np.__version__,
            "scipy_version": scipy.__version__,
            "python_version": platform.python_version(),
            "compute_wall_time_s": wall,
            "horizon_s": T_END,
            "dt_s": DT,
            "zn_search_step": ZN_STEP,
            "tolerances": {
                "gain": TOL_GAIN,
                "metric": TOL_METRIC,
                "experiment": TOL_EXPERIMENT,
                "gain_change_rel": GAIN_CHANGE_REL,
                "claim_printed_band": CLAIM_PRINTED_BAND,
                "claim_ours_band": CLAIM_OURS_BAND,
            },
            "saturated_pso": dict(sat_opts.__dict__),
            "experiment_duration_s": duration,
            "experiment_wall_time_s": {k: e.wall_s for k, e in exps.items()},
            "verdicts": [AGREES, DIFFERS, CANNOT, NOT_PRINTED, NOT_IN_PAPER, HOLDS, NOT_HOLD],
        },
        "tables": {t.key: t.to_dict() for p in parts for t in p.tables},
        "computations": {k: v for p in parts for k, v in p.computations.items()},
        "histories": {k: v for p in parts for k, v in p.histories.items()},
        "figures": [{"file": f.name, "caption": f.caption} for p in parts for f in p.figures],
    }
    data = json_value(data)
    text_json = json.dumps(data, indent=2, allow_nan=False) + "\n"

    target.mkdir(parents=True, exist_ok=True)
    from ..plotting import save_figure

    files: list[str] = []
    for p in parts:
        for f in p.figures:
            files.append(str(save_figure(f.draw(), target / f.name)))
    write_atomic(target / "tables.json", text_json)
    files.append(str(target / "tables.json"))
    figs = [(f.name, f.caption) for p in parts for f in p.figures]
    write_atomic(target / "report.md", render_report(paper, int(seed), parts, figs, wall))
    files.append(str(target / "report.md"))
    result = dict(data)
    result["files"] = files
    if return_experiments:
        result["experiments"] = {k: e.result for k, e in exps.items()}
    return result
