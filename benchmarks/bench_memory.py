"""Memory: the resident set of ``imrac run`` over a long simulated-time run, with and without
the session recorder, and how fast it grows.

Run: ``.venv/bin/python benchmarks/bench_memory.py`` (``--duration 60`` for a quick look,
``--json`` for machine-readable output, ``--no-record`` without the recorded case).

``imrac run --device virtual --controller imrac-zn --duration D --seed 1 --json`` (the
in-process virtual exoskeleton on its simulated time, as fast as the CPU goes) runs as a
subprocess, once as it is and once with ``--record DB``.  Every 0.25 s of wall time the
benchmark reads the child's ``VmRSS`` from ``/proc/PID/status``, and that of the child's own
children (``/proc/PID/task/*/children``): with ``--record`` the spawned session writer
(``multiprocessing`` spawn) and its resource tracker; and, beside it, the anonymous memory
(``RssAnon + VmSwap``: the heap, Python's arenas, array buffers), where a leak shows.
``VmRSS`` also counts file-backed pages (the interpreter, numpy's and numba's libraries) that
the kernel drops and reloads under memory pressure: on a busy machine it can shrink by tens of
MB during a run, hiding any growth.  Reported per process:

* start: the first sample after the run printed its ``imrac run: ...`` line (everything is
  imported and the plan designed; the control loop starts within a few milliseconds);
* end: the last sample before 98 % of the run (the loop's end, before the report is built);
  max: the largest sample after start;
* growth: a least-squares slope of the anonymous memory against simulated time over the
  middle 80 % of the run, in kB per simulated second, bytes per control period, and MB per
  30 minutes.  The
  run's progress is its CPU time (``/proc/PID/stat``) from the ``imrac run:`` line to the
  last sample, mapped linearly onto ``0..D`` simulated seconds: on simulated time every period
  costs the same CPU, whatever else the machine runs (wall time would stretch under load).

A 600 s run takes about 5 minutes of wall time per case on a 2-core machine (lock-step
simulated time runs at ~2x real time there).  RSS counts shared pages (the interpreter, numpy)
in every process that maps them: the rows do not add up to the machine's memory use.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

IMRAC = [sys.executable, "-m", "imrac"]
INTERVAL_S = 0.25
"""Wall seconds between RSS samples."""
TICKS = os.sysconf("SC_CLK_TCK")
FIT = (0.1, 0.9)
"""The part of the run (fractions of it) the growth is fitted over."""
END = 0.98
"""The "end" RSS: the last sample before this fraction of the run (the loop's end, before the
report is built and the process exits)."""


def _mem_kb(pid: int) -> tuple[int, int] | None:
    """``VmRSS`` and the anonymous memory (``RssAnon`` + ``VmSwap``: heap, arenas, array
    buffers) of ``pid`` in kB (None: the process is gone or a zombie)."""
    got: dict[str, int] = {}
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                key, _, rest = line.partition(":")
                if key in ("VmRSS", "RssAnon", "VmSwap"):
                    got[key] = int(rest.split()[0])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    if "VmRSS" not in got:
        return None
    return got["VmRSS"], got.get("RssAnon", got["VmRSS"]) + got.get("VmSwap", 0)


def _cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of ``pid`` so far (None: the process is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS


def _children(pid: int) -> list[int]:
    """Direct children of ``pid`` (every thread's ``children`` list, as the kernel keeps it)."""
    out: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except (FileNotFoundError, ProcessLookupError):
        return out
    for tid in tasks:
        try:
            with open(f"/proc/{pid}/task/{tid}/children") as f:
                out.extend(int(x) for x in f.read().split())
        except (FileNotFoundError, ProcessLookupError):
            continue
    return sorted(set(out))


def _label(pid: int) -> str:
    """What a child of ``imrac run`` is: the session writer or multiprocessing's tracker."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError):
        return f"pid {pid}"
    if "resource_tracker" in cmd:
        return "resource tracker"
    if "spawn_main" in cmd:
        return "session writer"
    return cmd.split(" ")[0].rsplit("/", 1)[-1] or f"pid {pid}"


def _slope(xy: list[tuple[float, float]]) -> float:
    """Least-squares slope of ``y`` on ``x`` (nan for fewer than 3 points)."""
    a = np.array(xy, dtype=float).reshape(-1, 2)
    if len(a) < 3 or np.ptp(a[:, 0]) == 0:
        return float("nan")
    return float(np.polyfit(a[:, 0], a[:, 1], 1)[0])


def _summary(
    series: list[tuple[float, int, int]], p_start: float, p_end: float, duration: float, rate: float
) -> dict[str, Any]:
    """Start, end, max and the fitted growth of one process's samples ``(progress, RSS kB,
    anonymous kB)`` (progress: the run's CPU seconds, ``p_start`` at its ``imrac run:`` line,
    ``p_end`` at its last sample)."""
    span = max(p_end - p_start, 1e-9)
    after = [((p - p_start) / span, rss, anon) for p, rss, anon in series if p >= p_start]
    if not after:
        return {}
    fit = [(f * duration, rss, anon) for f, rss, anon in after if FIT[0] <= f <= FIT[1]]
    anon_slope = _slope([(x, anon) for x, _, anon in fit])  # kB per simulated s
    before_end = [row for row in after if row[0] <= END] or [after[-1]]
    return {
        "start_kb": after[0][1],
        "end_kb": before_end[-1][1],
        "exit_kb": after[-1][1],
        "max_kb": max(rss for _, rss, _ in after),
        "anon_start_kb": after[0][2],
        "anon_end_kb": before_end[-1][2],
        "anon_max_kb": max(anon for _, _, anon in after),
        "fit_points": len(fit),
        "rss_growth_kb_per_s": _slope([(x, rss) for x, rss, _ in fit]),
        "growth_kb_per_s": anon_slope,
        "growth_b_per_period": anon_slope * 1024.0 / rate,
        "growth_mb_per_30min": anon_slope * 1800.0 / 1024.0,
    }


def run(duration: float, record: Path | None, rate: float = 1000.0) -> dict[str, Any]:
    """One ``imrac run`` (recorded to ``record`` if given), its RSS sampled as it runs."""
    cmd = [*IMRAC, "run", "--device", "virtual", "--controller", "imrac-zn", "--duration",
           f"{duration:g}", "--rate", f"{rate:g}", "--seed", "1", "--json"]  # fmt: skip
    if record is not None:
        cmd += ["--record", str(record)]
    t_line: list[float] = []
    err_lines: list[str] = []
    # One row per sample: (wall s, the run's CPU s, its RSS and anonymous kB); the children's
    # apart, on the run's CPU s.
    main: list[tuple[float, float, int, int]] = []
    kids: dict[int, tuple[str, list[tuple[float, int, int]]]] = {}
    with tempfile.TemporaryFile("w+") as out:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.PIPE, text=True)

        def read_stderr() -> None:
            assert proc.stderr is not None
            for line in proc.stderr:
                err_lines.append(line)
                if line.startswith("imrac run:") and not t_line:
                    t_line.append(time.perf_counter())

        reader = threading.Thread(target=read_stderr, daemon=True)
        reader.start()
        i = 0
        while proc.poll() is None:
            now = time.perf_counter()
            cpu, mem = _cpu_s(proc.pid), _mem_kb(proc.pid)
            if cpu is not None and mem is not None:
                main.append((now, cpu, *mem))
                for c in _children(proc.pid):
                    cmem = _mem_kb(c)
                    if cmem is not None:
                        kids.setdefault(c, (_label(c), []))[1].append((cpu, *cmem))
            i += 1
            time.sleep(max(0.0, t0 + i * INTERVAL_S - time.perf_counter()))
        t_exit = time.perf_counter()
        reader.join(timeout=10)
        out.seek(0)
        text = out.read()
    if not text.strip():
        raise RuntimeError(f"imrac run: {''.join(err_lines)[-500:]}")
    rep = json.loads(text)
    running = [row for row in main if t_line and row[0] >= t_line[0]]
    if not running:
        raise RuntimeError("no RSS sample after the 'imrac run:' line")
    sim = float(rep["duration_s"])
    p_start, p_end = running[0][1], running[-1][1]
    procs = {"imrac run": _summary([row[1:] for row in main], p_start, p_end, sim, rate)}
    for label, series in kids.values():
        name = label if label not in procs else f"{label} ({len(procs)})"
        procs[name] = _summary(series, p_start, p_end, sim, rate)
    loop_wall = running[-1][0] - running[0][0]
    return {
        "case": "--record" if record is not None else "plain",
        "simulated_s": sim,
        "wall_s": t_exit - t0,
        "loop_wall_s": loop_wall,
        "loop_cpu_s": p_end - p_start,
        "speed": sim / max(loop_wall, 1e-9),
        "final_state": rep["final_state"],
        "samples": rep["samples"],
        "processes": procs,
    }


def _mb(kb: float) -> str:
    return f"{kb / 1024:.1f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0, help="simulated s per run")
    ap.add_argument("--rate", type=float, default=1000.0, help="control rate, Hz")
    ap.add_argument("--no-record", action="store_true", help="the unrecorded case only")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs; load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for record in (None,) if args.no_record else (None, Path(tmp) / "s.db"):
            what = "recorded" if record is not None else "unrecorded"
            print(f"running {what}, {args.duration:g} simulated s ...", flush=True)
            rows.append(run(args.duration, record, args.rate))
    print(
        f"\n`imrac run --device virtual --controller imrac-zn --duration {args.duration:g} "
        f"--rate {args.rate:g} --seed 1 --json` (simulated s); RSS sampled every "
        f"{INTERVAL_S:g} s, growth fitted over {FIT[0]:.0%}..{FIT[1]:.0%} of the run\n"
    )
    print(
        "| case | process | wall s | sim/wall | RSS start MB | RSS end MB | RSS max MB "
        "| anon start MB | anon end MB | growth kB/sim s | B/period | MB per 30 min |"
    )
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        for name, p in r["processes"].items():
            if not p:
                continue
            print(f"| {r['case']} | {name} | {r['wall_s']:.0f} | {r['speed']:.2f}x "
                  f"| {_mb(p['start_kb'])} | {_mb(p['end_kb'])} | {_mb(p['max_kb'])} "
                  f"| {_mb(p['anon_start_kb'])} | {_mb(p['anon_end_kb'])} "
                  f"| {p['growth_kb_per_s']:.1f} | {p['growth_b_per_period']:.1f} "
                  f"| {p['growth_mb_per_30min']:.1f} |")  # fmt: skip
    bad = [r for r in rows if r["final_state"] != "completed"]
    if bad:
        print(f"\nFAILED: {len(bad)} runs did not complete ({bad[0]['final_state']})")
    if args.json:
        print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
