"""The clinic's background jobs run in processes of their own, below the server in priority,
and every ending is reported: a result, a refusal, a crash, a process that died; the server
itself keeps the priority it was started with."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from imrac.web._jobs import JOB_NICE, Jobs

from .conftest import thread_policies
from .test_web_auth import serving


def _where(*, progress: Any) -> dict[str, int]:
    progress(done=1, total=2)
    progress(done=2, message="half way")
    return {"pid": os.getpid(), "nice": os.getpriority(os.PRIO_PROCESS, 0)}


def _refuses(*, progress: Any) -> None:
    raise ValueError("population must be at least 2")


def _crashes(*, progress: Any) -> None:
    raise RuntimeError("a bug")


def _dies(*, progress: Any) -> None:
    os._exit(7)


def _sleeps(seconds: float, *, progress: Any) -> None:
    time.sleep(seconds)


def _ended(jobs: Jobs, job_id: int) -> dict[str, Any]:
    # A process start (a fresh interpreter) takes a few seconds on a busy machine.
    deadline = time.monotonic() + 120
    while (job := jobs.get(job_id)) is not None and job["status"] == "running":
        assert time.monotonic() < deadline, job
        time.sleep(0.05)
    assert job is not None
    return job


def test_a_job_runs_in_its_own_process_below_the_server_and_reports_progress() -> None:
    jobs = Jobs()
    try:
        job = _ended(jobs, jobs.start("tune", {"x": 1}, None, _where, on_done=dict))
    finally:
        jobs.close()
    assert job["status"] == "done", job
    assert job["result"]["pid"] != os.getpid()
    assert job["result"]["nice"] >= JOB_NICE
    assert job["done"] == 2 and job["total"] == 2 and job["message"] == "half way"
    assert job["settings"] == {"x": 1} and job["kind"] == "tune"


def test_every_ending_is_reported() -> None:
    jobs = Jobs()
    try:
        refused = _ended(jobs, jobs.start("tune", {}, None, _refuses))
        crashed = _ended(jobs, jobs.start("tune", {}, None, _crashes))
        died = _ended(jobs, jobs.start("tune", {}, None, _dies))
        bad_result = _ended(jobs, jobs.start("tune", {}, None, _where,
                                             on_done=lambda r: 1 / 0))  # fmt: skip
    finally:
        jobs.close()
    assert refused["status"] == "error" and refused["error"] == "population must be at least 2"
    assert crashed["status"] == "error" and crashed["error"] == "RuntimeError: a bug"
    assert died["status"] == "error" and "exit code 7" in died["error"], died
    assert bad_result["status"] == "error" and "ZeroDivisionError" in bad_result["error"]
    assert jobs.get(99) is None


def test_close_ends_the_jobs_still_running() -> None:
    jobs = Jobs()
    job_id = jobs.start("campaign", {}, 4, _sleeps, (600.0,))
    procs = list(jobs._procs)
    jobs.close()
    assert all(not p.is_alive() for p in procs)
    assert _ended(jobs, job_id)["status"] == "error"


def test_the_server_keeps_the_niceness_it_was_started_with(tmp_path: Path) -> None:
    """`imrac serve` no longer lowers its niceness (it took -10 where allowed, as root): beside
    a busy machine that starved the clinician's browser for seconds (docs/performance.md,
    "The live view's freezes").  Run as root this fails on the code before 88385f9."""
    ours = os.getpriority(os.PRIO_PROCESS, 0)
    with serving(str(tmp_path / "n.db")) as port:
        servers = [
            int(d.name) for d in Path("/proc").iterdir() if d.name.isdigit()
            and _cmdline(d).count(str(port).encode()) and b"serve" in _cmdline(d)
        ]  # fmt: skip
        assert len(servers) == 1, servers
        assert os.getpriority(os.PRIO_PROCESS, servers[0]) == ours
        # and no thread of it is real-time (only a session's e-stop watcher is, where allowed)
        policies = thread_policies(servers[0])
        assert policies and set(policies.values()) == {os.SCHED_OTHER}, policies


def _cmdline(proc: Path) -> bytes:
    try:
        return (proc / "cmdline").read_bytes()
    except OSError:
        return b""
