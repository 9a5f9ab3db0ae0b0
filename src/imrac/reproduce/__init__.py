"""Paper reproduction (``imrac reproduce``): the papers' tables recomputed, side by side.

An adapter: it runs the numerics (:mod:`imrac.plants`, :mod:`imrac.control`,
:mod:`imrac.sim`, :mod:`imrac.tuning`, :mod:`imrac.stability`) and writes ``report.md``,
``tables.json`` and PNG figures.  Nothing in the numerics imports it.

Every table row carries the paper's value (``paper``), ours (``ours``), the relative
difference ``(ours - paper) / |paper|`` (``rel_diff``) and a verdict:

* ``"agrees"`` — within the table's stated relative tolerance;
* ``"differs"`` — outside it;
* ``"cannot follow from the paper's equations"`` — the printed number is shown (with the
  computation, in the row's ``reason`` and in the report) to be impossible under the paper's
  own model and equations;
* ``"not printed in the paper"`` / ``"not in the paper"`` — no printed counterpart;
* ``"holds"`` / ``"does not hold"`` — a claim of a paper's text (table ``claims``),
  evaluated on the paper's printed numbers and on each of our walking experiments.

Reference values are the papers' printed numbers (:mod:`imrac.papers`, cited by table) and
nothing else; every "ours" number is computed here, never typed in.

Where each part is:

* ``_settings`` — grids, tolerances, verdict words, the walks' controllers;
* ``_table2_2019`` — 2019 Table 2 (Z-N gains, the ultimate point, eqs 30-32), Fig 6;
* ``_tuning_2023`` — the 2023 tuning runs (GA, PSO, Z-N, actuator-aware PSO), Figs 2, 4, 6;
* ``_tables_2023`` — 2023 Tables 3-5, the final objective values and iterations (Figs 2, 4);
* ``_actuator_2023`` — not in the paper: every gain set on the ±12 V 1 kHz loop;
* ``_findings_2023`` — why the 2023 objective values and Table 5 cannot follow;
* ``_walks`` — the walking experiments, their diagnostics and ME/AE/RMS tables;
* ``_table6_2023`` — 2023 Table 6, Figs 8-11; ``_table3_2019`` — 2019 Table 3, Figs 10-12;
* ``_claims`` — the papers' claims about their experiments, one by one;
* ``_findings_walks`` — what the walking numbers say;
* ``_report`` — the table model, formatting and ``report.md``; ``_run`` — :func:`reproduce`.
"""

from . import _report, _run, _settings
from ._report import *  # noqa: F403
from ._run import *  # noqa: F403
from ._settings import *  # noqa: F403

__all__ = [*_report.__all__, *_run.__all__, *_settings.__all__]
