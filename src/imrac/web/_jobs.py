"""Background jobs of the clinic (tuning, a patient's design, a campaign), each in a process
of its own, below the server and the control loop in priority.

In a thread of the server a job held the server's GIL for the length of each numba or numpy
call: an e-stop's request waited behind it.  Measured beside ``stress-ng --cpu 2`` with a
design computing in the server: 15-69 ms from press to zero duty, 2 of 5 presses over the
51 ms budget; in a process of its own, 10-24 ms (docs/performance.md, "The e-stop's path").
A job's process shares nothing with the server but a queue, and runs at :data:`JOB_NICE`:
the loop and the e-stop's request come first, on any machine (lowering one's own priority
needs no privilege).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["JOB_NICE", "Jobs"]

JOB_NICE = 10


def _job_main(fn: Callable[..., Any], args: tuple[Any, ...], out: Any) -> None:
    """A job's process: ``fn(*args, progress=...)``; progress, then the outcome, on ``out``."""
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, max(JOB_NICE, os.getpriority(os.PRIO_PROCESS, 0)))
    parent = multiprocessing.parent_process()

    def watch_parent() -> None:  # the server gone: nobody will read the outcome
        while parent is not None and parent.is_alive():
            time.sleep(0.5)
        os._exit(0)

    threading.Thread(target=watch_parent, daemon=True).start()

    def progress(**fields: Any) -> None:
        out.put(("progress", fields))

    try:
        out.put(("done", fn(*args, progress=progress)))
    except ValueError as exc:  # TuningError, CampaignError, SpecError: what the settings ask
        out.put(("error", str(exc)))
    except Exception as exc:  # reported, never a job left "running" for ever
        out.put(("error", f"{type(exc).__name__}: {exc}"))


class Jobs:
    """The server's background jobs: started, followed, and ended with the server."""

    def __init__(self) -> None:
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._jobs: dict[int, dict[str, Any]] = {}
        self._procs: list[Any] = []

    def start(
        self, kind: str, settings: dict[str, Any], total: int | None,
        fn: Callable[..., Any], args: tuple[Any, ...] = (),
        on_done: Callable[[Any], Any] | None = None,
    ) -> int:  # fmt: skip
        """Run ``fn(*args, progress=...)`` in a process of its own; its ``progress(**fields)``
        updates the job (``done``, ``total``, ``message``), and ``on_done`` (in the server)
        turns what it returned into the job's ``result``.  The job's id."""
        with self._lock:
            job_id = len(self._jobs) + 1
            job: dict[str, Any] = {
                "id": job_id, "kind": kind, "status": "running", "done": 0, "total": total,
                "settings": settings, "result": None, "error": None,
            }  # fmt: skip
            self._jobs[job_id] = job
            out = self._ctx.Queue()
            proc = self._ctx.Process(target=_job_main, args=(fn, args, out),
                                     name=f"imrac-{kind}-{job_id}")  # fmt: skip
            proc.start()
            self._procs.append(proc)
        threading.Thread(target=self._follow, args=(job, proc, out, on_done), daemon=True,
                         name=f"imrac-{kind}-{job_id}").start()  # fmt: skip
        return job_id

    def get(self, job_id: int) -> dict[str, Any] | None:
        """A copy of the job, or None."""
        job = self._jobs.get(job_id)
        return None if job is None else dict(job)

    @staticmethod
    def _follow(job: dict[str, Any], proc: Any, out: Any, on_done: Any) -> None:
        while True:
            try:
                kind, value = out.get(timeout=0.5)
            except queue.Empty:
                if not proc.is_alive():
                    try:  # what it said last may still be in the pipe
                        kind, value = out.get(timeout=1.0)
                    except queue.Empty:
                        job["error"] = f"the job's process ended (exit code {proc.exitcode})"
                        job["status"] = "error"
                        return
                else:
                    continue
            if kind == "progress":
                job.update(value)
                continue
            if kind == "done":
                try:
                    job["result"] = on_done(value) if on_done is not None else value
                    job["status"] = "done"
                except Exception as exc:
                    job["error"], job["status"] = f"{type(exc).__name__}: {exc}", "error"
            else:
                job["error"], job["status"] = str(value), "error"
            proc.join(10)
            return

    def close(self) -> None:
        """End the jobs still running (the server stops): they would report to nobody."""
        with self._lock:
            procs, self._procs = self._procs, []
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5.0)
            if p.is_alive():
                p.kill()
                p.join(5.0)


# ------------------------------------------------------------------------ the jobs themselves
# Top-level functions: a spawned process gets them by name.


def tune_job(body: dict[str, Any], *, progress: Callable[..., None]) -> dict[str, Any]:
    """``POST /api/tune``: tune one preset plant."""
    import numpy as np

    from ..tuning import tune

    r = tune(body["plant"], body["method"], controller=body["controller"],
             saturate=body["saturate"], rng=np.random.default_rng(body["seed"]),
             progress=lambda done, total: progress(done=done, total=total))  # fmt: skip
    return {"gains": r.gains, "objective": r.objective, "wall_s": r.wall_time_s}


def design_job(
    models: Any, settings: Any, version: str, body: dict[str, Any], *,
    progress: Callable[..., None],
) -> Any:  # fmt: skip
    """``POST /api/patients/{id}/designs``: the controller file (the server stores it)."""
    import dataclasses

    from ..experiments import design_controller

    spec = design_controller(models, settings, version=version,
                             progress=lambda msg: progress(message=msg)).spec  # fmt: skip
    return dataclasses.replace(spec, provenance={**spec.provenance, "body": body})


def campaign_job(spec: Any, *, progress: Callable[..., None]) -> dict[str, Any]:
    """``POST /api/campaign``: a campaign on the local pool (its workers at this priority)."""
    from ..campaign import run_campaign

    done = [0]

    def chunk_done(_i: int) -> None:
        done[0] += 1
        progress(done=done[0])

    return run_campaign(spec, progress=None, on_chunk=chunk_done).to_dict()
