"""The report's table model (:class:`Table`, :class:`Part`), number formatting, figure
helpers and the rendering of ``report.md``; the output directory check."""

from __future__ import annotations

import math
import platform
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import scipy

from .. import __version__
from .._outputs import OutputError, atomic_write_text
from .._outputs import check_output_dir as _check_output_dir
from ..sim import StepResponse
from ._settings import AGREES, DIFFERS, NOT_PRINTED, ReproduceError

__all__ = ["check_output_dir", "main_summary"]


def rel_diff(paper: float | None, ours: float | None) -> float | None:
    """``(ours - paper) / |paper|``; None when either is missing or not finite, or paper is 0."""
    if paper is None or ours is None:
        return None
    if not (math.isfinite(paper) and math.isfinite(ours)) or paper == 0.0:
        return None
    return (ours - paper) / abs(paper)


def compare(paper: float | None, ours: float | None, tol: float) -> dict[str, Any]:
    r = rel_diff(paper, ours)
    if paper is None:
        verdict = NOT_PRINTED
    elif r is None:
        verdict = DIFFERS
    else:
        verdict = AGREES if abs(r) <= tol else DIFFERS
    return {"paper": paper, "ours": ours, "rel_diff": r, "verdict": verdict}


def fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if not math.isfinite(x):
            return "—"
        if x == 0.0:
            return "0"
        a = abs(x)
        return f"{x:.3g}" if (a >= 1e5 or a < 1e-3) else f"{x:.5g}"
    if isinstance(v, list | tuple):
        return ", ".join(fmt(x) for x in v) if v else "—"
    return str(v)


def _pct(v: Any) -> str:
    if v is None or not math.isfinite(float(v)):
        return "—"
    return f"{100.0 * float(v):+.3g} %"


@dataclass
class Table:
    """One reproduced table: rows with ``paper``, ``ours``, ``rel_diff``, ``verdict``."""

    key: str
    title: str
    source: str
    tolerance: float | None
    columns: list[tuple[str, str]]
    rows: list[dict[str, Any]]
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "title": self.title,
            "source": self.source,
            "tolerance_rel": self.tolerance,
            "columns": [k for k, _ in self.columns],
            "rows": self.rows,
            "notes": self.notes,
        }

    def markdown(self) -> str:
        """The table as GitHub markdown, with its source, tolerance and notes."""
        lines = [f"### {self.title}", "", f"Source: {self.source}."]
        if self.tolerance is not None:
            lines[-1] += f" Verdict tolerance: |rel. diff| ≤ {100 * self.tolerance:g} %."
        lines.append("")
        lines.append("| " + " | ".join(h.replace("|", "\\|") for _, h in self.columns) + " |")
        lines.append("|" + "|".join("---" for _ in self.columns) + "|")
        for row in self.rows:
            cells = [
                _pct(row.get(k)) if k.startswith("rel_diff") else fmt(row.get(k))
                for k, _ in self.columns
            ]
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        for note in self.notes:
            lines.extend(["", note])
        return "\n".join(lines) + "\n"


@dataclass
class Figure:
    """A figure to draw once every number is computed: file name, caption, painter."""

    name: str
    caption: str
    draw: Callable[[], Any]


@dataclass
class Part:
    tables: list[Table] = field(default_factory=list)
    computations: dict[str, Any] = field(default_factory=dict)
    histories: dict[str, list[float]] = field(default_factory=dict)
    figures: list[Figure] = field(default_factory=list)
    findings: list[str] = field(default_factory=list)
    settings: list[str] = field(default_factory=list)
    findings_heading: str | None = None  # None: "Where the paper's numbers cannot follow"


def gain_text(g: Mapping[str, float]) -> str:
    return ", ".join(f"{k}={v:.4g}" for k, v in g.items())


def subset(resp: StepResponse, idx: Sequence[int]) -> StepResponse:
    """The members ``idx`` of a batched response (for separate figure panels)."""
    i = list(idx)
    return StepResponse(
        time=resp.time,
        outputs=resp.outputs[i],
        inputs=None if resp.inputs is None else resp.inputs[i],
        stable=resp.stable[i],
        poles=resp.poles[i],
        final_value=resp.final_value[i],
        view=resp.view,
        labels=tuple(resp.labels[k] if k < len(resp.labels) else "" for k in i),
        loop_num=resp.loop_num[i],
        loop_den=resp.loop_den[i],
    )


def step_panels_figure(
    panels: Sequence[tuple[str, StepResponse, Sequence[str]]], *, xlim: tuple[float, float] | None
) -> Any:
    from ..plotting import step_figure

    fig = step_figure(panels)
    if xlim is not None:
        for ax in fig.axes:
            ax.set_xlim(*xlim)
    return fig


def pct_plain(x: float | None) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{100 * x:.4g} %"


# --- output ---------------------------------------------------------------------------------
def check_output_dir(out: Path) -> None:
    """Refuse an output directory that cannot be used, before any work.

    The folder (or its nearest existing ancestor) gets a probe file created and removed
    (:func:`imrac._outputs.check_output_dir`): ``os.access`` says yes to ``/proc`` for root.

    Raises
    ------
    ReproduceError
        If ``out`` exists and is not a directory, or cannot be created or written.
    """
    try:
        _check_output_dir(out, "--out")
    except OutputError as exc:
        raise ReproduceError(str(exc)) from None


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory + rename."""
    atomic_write_text(path, text)


def _preamble(paper: str, seed: int, settings: Sequence[str], wall: float) -> str:
    lines = [
        "# Paper reproduction",
        "",
        f"Generated by `imrac reproduce --paper {paper} --seed {seed}` (imrac {__version__}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, Python "
        f"{platform.python_version()}); computation took {wall:.1f} s.",
        "",
        "Every number in the 'ours' columns is computed by this run; the 'paper' columns are "
        "the printed values, cited by table. Relative difference = (ours − paper)/|paper|. "
        "Verdicts: *agrees* (within the stated tolerance), *differs*, *cannot follow from "
        "the paper's equations* (shown impossible under the paper's own model and "
        "equations; the computation is in the section after the tables), *not printed in "
        "the paper*; the papers' claims about their experiments are checked one by one: "
        "*holds* / *does not hold*, with the reason.",
        "",
        "Settings:",
        "",
    ]
    lines.extend(f"- {s}" for s in settings)
    lines.append(f"- Random seed {seed}: every GA/PSO run uses `numpy.random.default_rng({seed})`.")
    return "\n".join(lines) + "\n"


def render_report(
    paper: str,
    seed: int,
    parts: Sequence[Part],
    figures: Sequence[tuple[str, str]],
    wall: float,
) -> str:
    settings = [s for p in parts for s in p.settings]
    chunks = [_preamble(paper, seed, settings, wall)]
    for p in parts:
        chunks.append("## Tables\n" if p is parts[0] else "")
        chunks.extend(t.markdown() for t in p.tables)
    chunks.append("## Where the paper's numbers cannot follow\n")
    for p in parts:
        if p.findings_heading is None:
            chunks.extend(f + "\n" for f in p.findings)
    for p in parts:
        if p.findings_heading is not None and p.findings:
            chunks.append(f"## {p.findings_heading}\n")
            chunks.extend(f + "\n" for f in p.findings)
    chunks.append("## Figures\n")
    for name, caption in figures:
        chunks.append(f"![{caption}]({name})\n\n*{name}*: {caption}\n")
    return "\n".join(c for c in chunks if c)


def main_summary(result: Mapping[str, Any]) -> str:
    """Short human summary of a :func:`reproduce` result (verdict counts and files)."""
    counts: dict[str, int] = {}
    for t in result["tables"].values():
        for row in t["rows"]:
            counts[row["verdict"]] = counts.get(row["verdict"], 0) + 1
    lines = [f"reproduced paper {result['meta']['paper']} (seed {result['meta']['seed']})"]
    lines.append("verdicts: " + ", ".join(f"{v}: {n}" for v, n in counts.items()))
    lines.extend(f"wrote {f}" for f in result["files"])
    return "\n".join(lines)
