"""Running a campaign: executors, chunk files, resume, progress (the I/O side).

Executors: ``local`` (a process pool, one worker per core), ``dask-local`` (a Dask
distributed cluster started for the run) or ``dask://HOST:PORT`` (an existing scheduler).
Dask is an optional extra, imported only when asked for.  Each finished chunk is written to
``OUT/chunks/chunk-NNNNN.parquet`` at once (atomically), so an interrupted campaign re-run with
``resume=True`` skips what is done; ``OUT/manifest.json`` holds the settings and a resume with
different settings is refused.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._outputs import atomic_output, atomic_write_text
from ..metrics import json_value
from ._core import CampaignError, CampaignSpec, chunk_seed, run_chunk, summarise

__all__ = ["CampaignResult", "run_campaign", "summary_markdown"]


@dataclass
class CampaignResult:
    """What :func:`run_campaign` produced."""

    spec: CampaignSpec
    table: dict[str, np.ndarray]
    summary: dict[str, Any]
    failed: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    wall_s: float = 0.0
    executor: str = "local"

    def plot(self) -> dict[str, Any]:
        """``rms_hist`` and ``rms_box`` figures (:func:`imrac.plotting.campaign_figures`;
        matplotlib imported only when called)."""
        from ..plotting import campaign_figures

        return campaign_figures(self)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (``imrac campaign --json``)."""
        out: dict[str, Any] = json_value(
            {
                **self.summary,
                "failed_chunks": self.failed,
                "resumed_chunks": self.skipped,
                "wall_s": self.wall_s,
                "executor": self.executor,
                "plant_simulations_per_s": (
                    self.summary["n_plants"] * len(self.spec.controllers) * 2 / self.wall_s
                    if self.wall_s > 0 else None
                ),
                "settings": self.spec.to_dict(),
            }
        )  # fmt: skip
        return out


def _chunk_path(out: Path, i: int) -> Path:
    return out / "chunks" / f"chunk-{i:05d}.parquet"


def _write_table(path: Path, table: dict[str, np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as tmp:
        pq.write_table(pa.table({k: np.asarray(v) for k, v in table.items()}), tmp)


def _close_dask(client: Any, cluster: Any) -> None:
    client.close()
    if cluster is not None:
        cluster.close()


def _read_table(path: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return {name: t.column(name).to_numpy() for name in t.column_names}


def _concat(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if not parts:
        return {}
    keys = list(parts[0])
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def _progress(done: int, total: int, plants: int, t0: float, stream: Any) -> None:
    if stream is None:
        return
    width = 30
    fill = int(width * done / max(total, 1))
    el = time.monotonic() - t0
    stream.write(
        f"\rcampaign [{'#' * fill}{'.' * (width - fill)}] {done}/{total} chunks, "
        f"{plants} plants, {el:6.1f} s"
    )
    if done == total:
        stream.write("\n")
    stream.flush()


def _submit_local(spec: CampaignSpec, todo: list[int], workers: int | None) -> Iterator[Any]:
    ctx = multiprocessing.get_context("spawn")
    n = workers or min(os.cpu_count() or 1, len(todo)) or 1
    with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
        futures = {pool.submit(run_chunk, spec, i): i for i in todo}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            try:
                yield i, fut.result(), None
            except Exception as exc:  # reported with the chunk's seed; the others go on
                yield i, None, exc


def _connect_dask(executor: str) -> tuple[Any, Any]:
    """``(client, cluster)`` for a Dask executor, connected now: an unreachable scheduler is
    refused before the output folder gets anything (a generator would connect only once the
    manifest is written)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise CampaignError(
            "the Dask executor needs dask[distributed]: pip install 'imrac[dask]'"
        ) from None
    if executor == "dask-local":
        cluster = LocalCluster(
            n_workers=min(os.cpu_count() or 1, 2), threads_per_worker=1, processes=True,
            dashboard_address=None,
        )  # fmt: skip
        return Client(cluster), cluster
    address = "tcp://" + executor[len("dask://") :]
    shown = address if len(address) <= 80 else address[:77] + "..."
    try:
        return Client(address, timeout=10), None
    except (OSError, ValueError, TypeError) as exc:
        # OSError: nothing listens; ValueError/TypeError: an address Dask cannot parse.
        raise CampaignError(f"cannot reach the Dask scheduler at {shown}: {exc}") from None


def _submit_dask(spec: CampaignSpec, todo: list[int], client: Any, cluster: Any) -> Iterator[Any]:
    from dask.distributed import as_completed

    try:
        futures = {client.submit(run_chunk, spec, i, pure=False): i for i in todo}
        for fut in as_completed(list(futures)):
            i = futures[fut]
            try:
                yield i, fut.result(), None
            except Exception as exc:
                yield i, None, exc
    finally:
        _close_dask(client, cluster)


def run_campaign(
    spec: CampaignSpec,
    *,
    executor: str = "local",
    out: Path | None = None,
    resume: bool = False,
    workers: int | None = None,
    progress: Any = sys.stderr,
    on_chunk: Callable[[int], None] | None = None,
) -> CampaignResult:
    """Run every chunk of ``spec`` on ``executor``; write chunk files under ``out``.

    Parameters
    ----------
    spec : CampaignSpec
    executor : {"local", "dask-local"} or "dask://HOST:PORT"
    out : Path, optional
        Directory for ``manifest.json``, ``chunks/`` and the results (needed for ``resume``).
    resume : bool
        Skip the chunks whose files exist (the manifest must match ``spec``).
    workers : int, optional
        Local pool size (default: one per core).
    progress : file, optional
        Where the progress bar goes (stderr; None: silent).
    """
    if executor not in ("local", "dask-local") and not executor.startswith("dask://"):
        raise CampaignError(
            f"executor must be local, dask-local or dask://HOST:PORT, got {executor!r}"
        )
    if resume and out is None:
        raise CampaignError("--resume needs --out (where the finished chunks are)")
    t0 = time.monotonic()
    done: dict[int, dict[str, np.ndarray]] = {}
    skipped: list[int] = []
    manifest = None if out is None else out / "manifest.json"
    settings = spec.to_dict()
    settings.pop("fail_chunks")
    if out is not None and manifest is not None and manifest.exists():
        if not resume:
            raise CampaignError(f"{out} holds a campaign already: use --resume or another --out")
        try:
            old = json.loads(manifest.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError):
            raise CampaignError(f"--resume: {manifest} is not a campaign manifest") from None
        if not isinstance(old, dict):
            raise CampaignError(f"--resume: {manifest} is not a campaign manifest")
        if old != settings:
            diff = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
            raise CampaignError(
                f"--resume: {out} holds a campaign with other settings ({', '.join(diff)}"
                " differ; a manifest from an older imrac may lack newer settings)"
            )
    # The executor is up before anything is written: a failure leaves --out as it was.
    dask = _connect_dask(executor) if executor != "local" else None
    if out is not None and manifest is not None:
        try:
            out.mkdir(parents=True, exist_ok=True)
            if not manifest.exists():
                atomic_write_text(manifest, json.dumps(settings, indent=2) + "\n")
        except BaseException:
            if dask is not None:
                _close_dask(*dask)
            raise
        if resume:
            for i in range(spec.n_chunks):
                p = _chunk_path(out, i)
                if p.exists():
                    done[i] = _read_table(p)
                    skipped.append(i)
    todo = [i for i in range(spec.n_chunks) if i not in done]
    if not todo and dask is not None:  # every chunk resumed: the generator never runs
        _close_dask(*dask)
    failed: list[dict[str, Any]] = []
    source = (
        _submit_local(spec, todo, workers) if dask is None
        else _submit_dask(spec, todo, *dask)
    )  # fmt: skip
    plants = sum(len(t["plant"]) for t in done.values())
    _progress(len(done), spec.n_chunks, plants, t0, progress if todo else None)
    if todo:
        for i, table, exc in source:
            if exc is not None:
                seq = chunk_seed(spec, i)
                failed.append({
                    "chunk": i, "seed": spec.seed, "spawn_key": list(seq.spawn_key),
                    "error": f"{type(exc).__name__}: {exc}",
                })  # fmt: skip
            else:
                done[i] = table
                plants += len(table["plant"])
                if out is not None:
                    _write_table(_chunk_path(out, i), table)
            if on_chunk is not None:
                on_chunk(i)
            _progress(len(done) + len(failed), spec.n_chunks, plants, t0, progress)
    table = _concat([done[i] for i in sorted(done)])
    summary = summarise(spec, table)
    result = CampaignResult(
        spec, table, summary, sorted(failed, key=lambda f: f["chunk"]), skipped,
        time.monotonic() - t0, executor,
    )  # fmt: skip
    if out is not None and table:
        _write_table(out / "results.parquet", table)
        atomic_write_text(out / "summary.json", json.dumps(result.to_dict(), indent=2) + "\n")
        atomic_write_text(out / "summary.md", summary_markdown(result))
    return result


def summary_markdown(result: CampaignResult) -> str:
    """The summary as a markdown report."""
    s = result.spec
    lines = [
        f"# Robustness campaign: {result.summary['n_plants']} perturbed {s.family} plants",
        "",
        (
            f"Each transfer-function coefficient scaled within ±{s.perturb:g} ({s.distribution}), "
            "each joint on its own (exact ZOH); "
            if s.target == "coefficients"
            else f"Every link and motor parameter of the virtual leg scaled within ±{s.perturb:g} "
            f"({s.distribution}), hip and knee together through the nonlinear leg (RK4); "
        )
        + f"{s.duration_s:g} s of walking at {1 / s.dt:g} Hz; 8-bit PWM, ±12 V, "
        f"{s.encoder_cpr} counts/rev, {s.noise_std_rad:g} rad noise, {s.delay_samples} sample(s) "
        f"of delay; seed {s.seed}; {'robust' if s.robust else 'plain'} MIT rule.",
        "",
        "| controller | joint | RMS p5 | RMS p50 | RMS p95 | ME p95 | diverged |",
        "|---|---|---|---|---|---|---|",
    ]

    def f(v: Any) -> str:
        return "—" if v is None else f"{v:.4f}"

    for c, joints in result.summary["summary"].items():
        for j, d in joints.items():
            div = "—" if d["diverged"] is None else f"{d['diverged']:.1%}"
            lines.append(
                f"| {c} | {j} | {f(d['rms_p5'])} | {f(d['rms_p50'])} | {f(d['rms_p95'])} | "
                f"{f(d['me_p95'])} | {div} |"
            )
    beats = result.summary.get("share_imrac_beats_mrac") or {}
    if beats:
        shares = ", ".join(f"{j} {v:.1%}" for j, v in beats.items() if v is not None)
        lines += ["", "Share of plants on which IMRAC tracks better than MRAC (lower RMS, or MRAC "
                  f"diverged and IMRAC did not): {shares}."]  # fmt: skip
    if result.failed:
        lines += ["", "Failed chunks (re-run with their seed):", ""]
        lines += [f"- chunk {x['chunk']} (seed {x['seed']}, spawn key {x['spawn_key']}): "
                  f"{x['error']}" for x in result.failed]  # fmt: skip
    lines += ["", f"Wall time {result.wall_s:.1f} s on `{result.executor}`.", ""]
    return "\n".join(lines)
