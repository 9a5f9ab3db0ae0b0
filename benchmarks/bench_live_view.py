"""The live view's smoothness beside ``stress-ng --cpu 2``, and where a dip comes from (issue #16).

Run: ``.venv/bin/python benchmarks/bench_live_view.py`` (``--sessions N`` per tree, ``--seconds S``
measured per session, ``--src DIR`` (repeatable) or ``--baseline REV`` to compare source trees
side by side, interleaved; ``--width PX`` of the page; ``--perf DIR`` to add ``perf sched record``
of each session; ``--json``).

Each session is the 60 s browser test's (``tests/test_web_e2e.py``): a fresh ``imrac serve`` on
the virtual exoskeleton (SQLite), one Debian Chromium page at 768 px, a patient, Start, and the
live view measured for ``--seconds`` once it draws.  What is logged, and why:

- in the page, every message of the live stream (arrival time, and the loop's time of its
  newest sample, ``epoch``: arrival minus that is the whole path upstream of the page, loop to
  server to browser) and every animation frame the page draws with (its start and how long the
  drawing took): a window with fewer updates than messages lost frames in the page, one with
  fewer messages than samples lost them upstream;
- every 20 ms, ``/proc/PID/task/TID/schedstat`` of every thread of Chromium's processes (its
  frames come from the renderer's compositor thread and the GPU process's display compositor,
  not only the main thread) and of the server's and the session's processes: time run and
  time spent runnable but waiting for a CPU.  A freeze whose threads were waiting, not
  running, was the scheduler's.

Reported per session: updates, messages and samples per second in each 10 s window (the test's
figures), the longest gap between drawn frames and between messages, draw time percentiles,
the upstream latency's percentiles, and for each gap over 150 ms which threads waited for how
long in it.  Per tree: the lowest window and the count of gaps over 150 ms, side by side.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from bench_estop import _browser_under_load, _page, _served, _trees

VARIANTS = ("as-is", "pin0", "pin1", "other")
GAP_S = 0.150  # a frame or message gap reported with its threads' waits
SAMPLE_S = 0.020

# Logged from the page's start: each stream message and each frame the page draws with.
INIT = """(() => {
  const log = window.__imracBench = { msgs: [], draws: [] };
  const ES = window.EventSource;
  window.EventSource = function (...a) {
    const es = new ES(...a);
    es.addEventListener("message", (ev) => {
      const t = performance.now();
      let d = null; try { d = JSON.parse(ev.data); } catch (e) { d = null; }
      const s = (d && d.samples) || [];
      log.msgs.push([t, s.length, s.length ? s[s.length - 1].epoch : null]);
    });
    return es;
  };
  window.EventSource.prototype = ES.prototype;
  Object.assign(window.EventSource, { CONNECTING: 0, OPEN: 1, CLOSED: 2 });
  const raf = window.requestAnimationFrame.bind(window);
  window.requestAnimationFrame = (cb) => raf((ts) => {
    const t0 = performance.now(); cb(ts); log.draws.push([t0, performance.now() - t0]);
  });
})();"""
READ = "(() => ({origin: performance.timeOrigin, ...window.__imracBench}))()"
MARK = "(l => [performance.now(), l.updates, l.messages, l.seq])(window.imracLive)"


def _threads(pids: dict[int, str]) -> list[tuple[str, str]]:
    """(schedstat path, name) of every thread of ``pids``: Chromium's by process type and
    thread name; Python's by process, thread id and, for the loop, its real-time class."""
    out = []
    for pid, kind in pids.items():
        for tid in _tids(pid):
            name = _comm(pid, tid)
            if not kind.startswith("chromium"):
                fifo = _policy(tid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO
                name = f"{pid}/{'main' if tid == pid else tid}{' FIFO' if fifo else ''}"
            out.append((f"/proc/{pid}/task/{tid}/schedstat", f"{kind}/{name}"))
    return out


def _policy(tid: int) -> int:
    try:
        return os.sched_getscheduler(tid)
    except OSError:
        return -1


def _tids(pid: int) -> list[int]:
    try:
        return [int(t.name) for t in Path(f"/proc/{pid}/task").iterdir()]
    except OSError:
        return []


def _comm(pid: int, tid: int) -> str:
    try:
        return Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
    except OSError:
        return "?"


def _watched(server_pid: int) -> dict[int, str]:
    """Chromium's processes (by ``--type``) and the Python processes below the server."""
    children: dict[int, list[int]] = {}
    cmds: dict[int, list[bytes]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rpartition(")")[2].split()[1])
            cmds[int(stat.parent.name)] = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    out = {server_pid: "server"}
    todo = [server_pid]
    while todo:
        for c in children.get(todo.pop(), []):
            todo.append(c)
            if cmds.get(c) and b"python" in cmds[c][0]:
                out[c] = "python"
    for pid, cmd in cmds.items():
        # Chromium's child processes rewrite their command line as one string.
        args = b" ".join(cmd).split()
        if args and args[0].endswith(b"/chromium"):
            kind = next((a[7:].decode() for a in args if a.startswith(b"--type=")), "browser")
            out[pid] = f"chromium-{kind}"
    return out


class Sampler:
    """Every :data:`SAMPLE_S`: run and wait ns of each watched thread (schedstat)."""

    def __init__(self, server_pid: int) -> None:
        self.server_pid = server_pid
        self.rows: list[tuple[float, dict[str, tuple[int, int]]]] = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Sampler:
        self._t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._t.join()

    def _run(self) -> None:
        # The files stay open and are re-read from offset 0 (procfs regenerates them): opening
        # ~200 files every 20 ms cost the machine a fifth of a core, enough to skew the figures.
        fds: dict[str, tuple[int, str]] = {}
        n = 0
        while not self._stop.is_set():
            if n % 50 == 0:  # threads come and go (the writer, Chromium's)
                wanted = dict(_threads(_watched(self.server_pid)))
                for path in set(fds) - set(wanted):
                    os.close(fds.pop(path)[0])
                for path, name in wanted.items():
                    if path not in fds:
                        with contextlib.suppress(OSError):
                            fds[path] = (os.open(path, os.O_RDONLY), name)
            n += 1
            row: dict[str, tuple[int, int]] = {}
            for fd, name in fds.values():
                try:
                    run, wait, _ = os.pread(fd, 128, 0).split()
                except (OSError, ValueError):
                    continue
                old = row.get(name, (0, 0))
                row[name] = (old[0] + int(run), old[1] + int(wait))
            self.rows.append((time.time(), row))
            time.sleep(SAMPLE_S)
        for fd, _ in fds.values():
            os.close(fd)

    def between(self, t0: float, t1: float) -> dict[str, tuple[float, float]]:
        """Run and wait seconds per thread name from ``t0`` to ``t1`` (epoch s)."""
        a = next((r for t, r in reversed(self.rows) if t <= t0), self.rows[0][1])
        b = next((r for t, r in self.rows if t >= t1), self.rows[-1][1])
        out = {}
        for name, (run, wait) in b.items():
            r0, w0 = a.get(name, (run, wait))
            if run - r0 or wait - w0:
                out[name] = ((run - r0) / 1e9, (wait - w0) / 1e9)
        return out


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(q * (len(xs) - 1)))]


def _longest(xs: list[list[float]]) -> float:
    """The longest interval between successive entries' times, ms."""
    return round(max((b[0] - a[0] for a, b in itertools.pairwise(xs)), default=float("nan")))


def _loop_threads(server_pid: int) -> list[int]:
    """The real-time threads of the Python processes below the server: the session's loop."""
    return [tid for pid, kind in _watched(server_pid).items() if kind == "python"
            for tid in _tids(pid)
            if _policy(tid) & ~getattr(os, "SCHED_RESET_ON_FORK", 0) == os.SCHED_FIFO]  # fmt: skip


def _vary(variant: str, server_pid: int) -> None:
    """An experiment on the running session's loop thread (``as-is``: none)."""
    if variant == "as-is":
        return
    loops = _loop_threads(server_pid)
    if not loops:
        raise SystemExit(f"--variant {variant}: the loop is not real-time here (root needed)")
    for tid in loops:
        if variant.startswith("pin"):
            os.sched_setaffinity(tid, {int(variant[3:])})
        elif variant == "other":
            os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))


def _session(browser: Any, src: Path, work: Path, seconds: float, width: int,
             perf: Path | None, variant: str = "as-is") -> dict[str, Any]:  # fmt: skip
    with _served(src, work, with_pid=True) as (url, server_pid):
        page = _page(browser, url, width=width, init=INIT)
        page.fill("#session-form input[name=duration_s]", str(seconds + 20))
        page.click("#start")
        page.wait_for_function("() => window.imracLive.state === 'running' && "
                               "window.imracLive.n > 5", timeout=120_000)  # fmt: skip
        _vary(variant, server_pid)
        recorder = None
        if perf is not None:
            recorder = subprocess.Popen(["perf", "sched", "record", "-o", str(perf)],
                                        stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)  # fmt: skip
        with Sampler(server_pid) as sampler:
            marks = []
            for k in range(round(seconds / 10) + 1):
                marks.append(page.evaluate(MARK))
                if k < round(seconds / 10):
                    page.wait_for_timeout(10_000)
            log = page.evaluate(READ)
        if recorder is not None:
            recorder.send_signal(2)
            recorder.wait(60)
        page.click("#estop")
        page.wait_for_function("() => window.imracLive.state === 'ended'", timeout=120_000)
        page.close()
    o = log["origin"] / 1000.0
    t_first, t_last = marks[0][0], marks[-1][0]
    msgs = [m for m in log["msgs"] if t_first <= m[0] <= t_last]
    draws = [d for d in log["draws"] if t_first <= d[0] <= t_last]
    windows = [[round((b[i] - a[i]) / ((b[0] - a[0]) / 1000.0), 2) for i in (1, 2, 3)]
               for a, b in itertools.pairwise(marks)]  # fmt: skip
    gaps = []
    for kind, xs in (("frame", [d[0] for d in draws]), ("message", [m[0] for m in msgs])):
        for a, b in itertools.pairwise(xs):
            if (b - a) / 1000.0 > GAP_S:
                t0, t1 = o + a / 1000.0, o + b / 1000.0
                waits = sampler.between(t0, t1)
                worst = sorted(waits.items(), key=lambda kv: -kv[1][1])[:4]
                gaps.append({
                    "kind": kind, "at_s": round((a - t_first) / 1000.0, 2),
                    "gap_ms": round(b - a), "waited_ms": {
                        k: [round(run * 1e3), round(wait * 1e3)] for k, (run, wait) in worst
                    },
                })  # fmt: skip
    upstream = [(o + m[0] / 1000.0 - m[2]) * 1e3 for m in msgs if m[2] is not None]
    draw_ms = [d[1] for d in draws]
    return {
        "windows (updates, messages, samples per s)": windows,
        "lowest updates/s": min(w[0] for w in windows),
        "longest frame gap ms": _longest(draws),
        "longest message gap ms": _longest(msgs),
        "draw ms p50/p99/max": [round(_pct(draw_ms, q), 1) for q in (0.5, 0.99, 1.0)],
        "upstream ms p50/p99/max": [round(_pct(upstream, q), 1) for q in (0.5, 0.99, 1.0)],
        "gaps": gaps,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", action="append", default=[])
    ap.add_argument("--baseline", help="git revision whose src is measured first")
    ap.add_argument("--sessions", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--width", type=int, default=768)
    ap.add_argument("--perf", type=Path, help="directory for perf sched record files")
    ap.add_argument("--variant", action="append", choices=VARIANTS,
                    help="an experiment on the loop's thread once running (repeatable, "
                         "interleaved): as-is, pinN (to CPU N), other (SCHED_OTHER)")  # fmt: skip
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.sessions < 1 or not (10 <= args.seconds <= 600) or args.width < 320:
        ap.error("--sessions >= 1, --seconds 10-600, --width >= 320")
    stress = shutil.which("stress-ng")
    if stress is None:
        raise SystemExit("needs stress-ng (scripts/test installs it)")
    if args.perf is not None and shutil.which("perf") is None:
        raise SystemExit("--perf needs perf (linux-perf)")
    results: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        trees, labels = _trees(args.src, args.baseline, Path(tmp))
        if args.perf is not None:
            args.perf.mkdir(parents=True, exist_ok=True)
        browser = _browser_under_load(stack, stress, 7200)
        variants = args.variant or ["as-is"]
        runs = [(t, lab, v) for t, lab in zip(trees, labels, strict=True) for v in variants]
        for r in range(args.sessions):
            for i, (tree, label, variant) in enumerate(runs):
                work = Path(tmp) / f"s{r}-{i}"
                work.mkdir()
                perf = None if args.perf is None else args.perf / f"s{r}-{i}.data"
                one = _session(browser, tree, work, args.seconds, args.width, perf, variant)
                name = label if variant == "as-is" else f"{label} [{variant}]"
                results.setdefault(name, []).append(one)
                print(f"session {r + 1}/{args.sessions} {name}: lowest "
                      f"{one['lowest updates/s']} updates/s, longest frame gap "
                      f"{one['longest frame gap ms']} ms", file=sys.stderr)  # fmt: skip
    if args.json:
        print(json.dumps(results, indent=1))
        return 0
    for label, sessions in results.items():
        print(f"## {label}")
        for k, s in enumerate(sessions):
            print(f"session {k + 1}: " + json.dumps({k2: v for k2, v in s.items() if k2 != "gaps"}))
            for g in s["gaps"]:
                print("   gap " + json.dumps(g))
    print(
        "tree | sessions | lowest window updates/s (min, median) | gaps > 150 ms | "
        "longest frame gap ms"
    )
    for label, sessions in results.items():
        low = [s["lowest updates/s"] for s in sessions]
        print(
            f"{label} | {len(sessions)} | {min(low)}, {statistics.median(low)} | "
            f"{sum(len(s['gaps']) for s in sessions)} | "
            f"{max(s['longest frame gap ms'] for s in sessions)}"
        )
    return 0


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main())
