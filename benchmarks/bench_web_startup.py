"""Clinic session start-up (issue #16): how long ``POST /api/sessions`` takes before the loop
runs, and the part the recorder's writer process plays in it.

Run: ``.venv/bin/python benchmarks/bench_web_startup.py`` (idle, then beside
``stress-ng --cpu 2``; ``--load idle`` or ``--load stress`` for one of them, ``--repeat 3`` for
a quick look, ``--before none`` without the previous commit's row, ``--json`` for
machine-readable output).  About 10 minutes on a 2-core machine with the defaults.

For each load (idle; ``stress-ng --cpu 2`` started as a subprocess beside the measurement and
stopped after it):

1. Component, in this one warm process (``imrac.store`` imported, one recorder opened and
   closed first, not counted): ``SessionRecorder(db, meta)``, which spawns its writer process
   (a fresh interpreter importing the store: the path every session took before this issue),
   against ``SessionRecorder(db, meta, writer=SessionWriter())`` with writers created ahead of
   time (the new path: what the clinic's standby does), alternately, ``--repeat`` times each.
   The writers are created together, at least ``--lead`` seconds before the first is used and
   only once their processes have gone quiet (their CPU time still for 1 s: the interpreter has
   imported what it needs and waits on its pipe).  Each recorder is closed (not timed).
2. End to end, in a fresh server process (the benchmark runs itself as a subprocess):
   ``create_app(db)`` under ``fastapi.testclient.TestClient`` (its lifespan starts the standby
   session process) on a store with one physiotherapist and one patient; logged in once.
   *warm*: wait until the standby is warm (``_STANDBY``'s worker has set ``ready`` and its
   process tree, the standby and its writer, has gone quiet for 1 s), then time
   ``POST /api/sessions`` (default controller ``imrac-zn``, ``duration_s`` 0.3) on the client
   and read ``startup_s`` (the server's own figure: from ``LiveSession.start`` to the session
   process's "started", the record and the device open) from the answer; wait for the end
   (``GET /api/sessions/live`` until not running), then for the next standby; ``--repeat``
   sessions.  *cold*: after the previous session's end, the standby prepared for the next one is
   taken and dismissed at once (``_STANDBY.take().dismiss()``; the benchmark waits until it and
   its writer process have exited or gone quiet), so ``LiveSession.start`` finds none and spawns
   a fresh session process (``standby: none`` in the answer): ``--cold`` sessions.
   *before*: the warm case once more on the previous commit's source (``--before REV``,
   default ``25a217f~1``: the standby without the writer ahead; ``git archive`` into a
   temporary directory, put first on ``PYTHONPATH`` of that server process); its first standby
   compiles the numba kernels into that copy's cache, which the wait for a warm standby covers.

Reported: median and max seconds, and the ratios old/new.  BLAS threads are pinned to 1.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TICKS = os.sysconf("SC_CLK_TCK")
QUIET_S = 1.0
"""A process tree is quiet when it used at most :data:`QUIET_CPU_S` of CPU over this long."""
QUIET_CPU_S = 0.03
WAIT_TIMEOUT_S = 240.0
SESSION = {"patient_id": 1, "duration_s": 0.3}
META = {"device": "virtual", "controller": "imrac-zn", "rate_hz": 1000.0}


# ------------------------------------------------------------------------------ processes


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of ``pid`` (0 once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rpartition(")")[2].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / TICKS


def _tree(pid: int) -> list[int]:
    """``pid`` and its descendants (every thread's ``children`` list)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except (FileNotFoundError, ProcessLookupError):
            continue
        for tid in tasks:
            try:
                with open(f"/proc/{p}/task/{tid}/children") as f:
                    todo.extend(int(x) for x in f.read().split())
            except (FileNotFoundError, ProcessLookupError):
                continue
    return out


def _wait_quiet(pids: list[int], since: float, min_s: float = 0.0) -> float:
    """Wait until the trees of ``pids`` are quiet (and ``min_s`` has passed since ``since``,
    a ``perf_counter`` time); the seconds since ``since``."""
    last = None
    while True:
        cpu = sum(_cpu_s(q) for p in pids for q in _tree(p))
        now = time.perf_counter()
        if last is not None and cpu - last <= QUIET_CPU_S and now - since >= min_s:
            return now - since
        if now - since > WAIT_TIMEOUT_S:
            raise RuntimeError(f"processes {pids} did not go quiet in {WAIT_TIMEOUT_S:g} s")
        last = cpu
        time.sleep(QUIET_S)


def _stats(xs: list[float]) -> dict[str, Any]:
    nan = float("nan")
    return {"n": len(xs), "median_s": statistics.median(xs) if xs else nan,
            "max_s": max(xs) if xs else nan, "all_s": [round(x, 3) for x in xs]}  # fmt: skip


# ------------------------------------------------------------------------------ component


def component(tmp: Path, repeat: int, lead_s: float) -> dict[str, Any]:
    """``SessionRecorder`` spawning its writer vs given one created ahead, in this process."""
    from imrac.store import SessionRecorder, SessionWriter, engine_for

    db = str(tmp / "component.db")
    engine_for(db).dispose()
    SessionRecorder(db, META).close("completed", {})  # this process's own paths warm
    t_made = time.perf_counter()
    writers = [SessionWriter() for _ in range(repeat)]
    waited = _wait_quiet([w.proc.pid for w in writers], t_made, lead_s)
    old: list[float] = []
    new: list[float] = []
    leads: list[float] = []
    for w in writers:
        t = time.perf_counter()
        rec = SessionRecorder(db, META)
        old.append(time.perf_counter() - t)
        rec.close("completed", {})
        t = time.perf_counter()
        leads.append(t - t_made)
        rec = SessionRecorder(db, META, writer=w)
        new.append(time.perf_counter() - t)
        rec.close("completed", {})
    return {"old": _stats(old), "new": _stats(new), "writers_quiet_after_s": round(waited, 2),
            "min_lead_s": round(min(leads), 2)}  # fmt: skip


# ------------------------------------------------------------------------------ end to end


def _make_store(path: str) -> None:
    from sqlalchemy.orm import Session

    from imrac.store import engine_for
    from imrac.web import hash_password
    from imrac.web._models import Patient, User

    engine = engine_for(path)
    with Session(engine) as s:
        s.add(Patient(name="Ada", body_mass_kg=62.0, thigh_length_m=0.44, shank_length_m=0.42,
                      record_number="R-1", date_of_birth="1958-07-02"))  # fmt: skip
        s.flush()
        s.add(User(username="physio", password_hash=hash_password("physio-secret"),
                   role="physiotherapist"))  # fmt: skip
        s.commit()
    engine.dispose()


def _wait_standby(live: Any) -> float:
    """Wait for a warm standby (its warm-up over and its process tree quiet); seconds."""
    t0 = time.perf_counter()
    while True:
        worker = live._STANDBY._worker
        if worker is not None and worker.ready.is_set():
            return _wait_quiet([worker.proc.pid], t0)
        if time.perf_counter() - t0 > WAIT_TIMEOUT_S:
            raise RuntimeError("no warm standby")
        time.sleep(0.1)


def _dismiss_standby(live: Any) -> float:
    """Dismiss the standby (prepared after the last session, warm or not) and wait until it
    and its writer process have exited or gone quiet: the next session has none; seconds."""
    t0 = time.perf_counter()
    while live._STANDBY.process is None:  # prepared when a session's end is reported
        if time.perf_counter() - t0 > WAIT_TIMEOUT_S:
            raise RuntimeError("no standby to dismiss")
        time.sleep(0.05)
    worker = live._STANDBY.take()
    if worker is None:
        return time.perf_counter() - t0
    pids = _tree(worker.proc.pid)
    worker.dismiss()
    return _wait_quiet(pids, t0)


def _wait_end(c: Any) -> str:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < WAIT_TIMEOUT_S:
        r = c.get("/api/sessions/live")
        if r.status_code == 200 and not r.json()["running"]:
            return str(r.json().get("final_state"))
        time.sleep(0.05)
    raise RuntimeError("the session did not end")


def end_to_end(repeat: int, cold: int) -> dict[str, Any]:
    """Warm and cold session starts through the API (run in a server process of its own)."""
    from fastapi.testclient import TestClient

    from imrac.web import _live, create_app

    out: dict[str, Any] = {"source": str(Path(_live.__file__).resolve().parents[2])}
    with tempfile.TemporaryDirectory() as tmp:
        db = str(Path(tmp) / "web.db")
        _make_store(db)
        with TestClient(create_app(db)) as c:
            r = c.post("/api/login", json={"username": "physio", "password": "physio-secret"})
            h = {"X-CSRF-Token": r.json()["csrf"]}
            for case, n in (("warm", repeat), ("cold", cold)):
                rows = []
                for _ in range(n):
                    waited = _dismiss_standby(_live) if case == "cold" else _wait_standby(_live)
                    t = time.perf_counter()
                    r = c.post("/api/sessions", json=SESSION, headers=h)
                    post_s = time.perf_counter() - t
                    if r.status_code != 201:
                        raise RuntimeError(f"POST /api/sessions: {r.status_code} {r.text}")
                    ans = r.json()
                    rows.append({"post_s": round(post_s, 3), "startup_s": ans["startup_s"],
                                 "standby": ans["standby"], "standby_wait_s": round(waited, 1),
                                 "final_state": _wait_end(c)})  # fmt: skip
                out[case] = {
                    "sessions": rows,
                    "post": _stats([x["post_s"] for x in rows]),
                    "startup": _stats([x["startup_s"] for x in rows]),
                }
    return out


def _child(args: list[str], src: Path | None) -> dict[str, Any]:
    """This script's end-to-end part in a fresh server process (``src``: the package's source
    tree to import, first on ``PYTHONPATH``)."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(src), *filter(None, [env.get("PYTHONPATH")])])
    proc = subprocess.run(
        [sys.executable, __file__, "--child", *args], env=env, capture_output=True, text=True,
        timeout=1800,
    )  # fmt: skip
    if proc.returncode != 0:
        raise RuntimeError(f"end-to-end run failed:\n{proc.stderr[-2000:]}")
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def _extract(rev: str, dest: Path) -> Path:
    """``src/`` of commit ``rev`` under ``dest`` (``git archive``)."""
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True,
                             capture_output=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest / "src"


# ------------------------------------------------------------------------------ load


def _start_stress() -> subprocess.Popen[bytes]:
    exe = shutil.which("stress-ng")
    if exe is None:
        raise SystemExit("stress-ng is not on the PATH (--load idle runs without it)")
    proc = subprocess.Popen([exe, "--cpu", "2", "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    time.sleep(2.0)  # its workers running
    return proc


def _stop_stress(proc: subprocess.Popen[bytes]) -> None:
    proc.terminate()  # stress-ng stops its own workers
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)  # its own session: only its workers
        proc.wait(10)


# ------------------------------------------------------------------------------ report


def _ratio(a: float, b: float) -> str:
    return f"{a / b:.1f}×" if b > 0 else "–"


def _print_table(results: list[dict[str, Any]], rev: str | None) -> None:
    print("\n| load | what | n | median s | max s |")
    print("|---|---|---:|---:|---:|")
    for res in results:
        load = res["load"]
        comp = res["component"]
        rows = [
            ("`SessionRecorder(db, meta)`: spawns its writer (old)", comp["old"]),
            ("`SessionRecorder(db, meta, writer=SessionWriter())` made ahead (new)", comp["new"]),
        ]
        e2e = res["e2e"]
        rows += [
            ("`POST /api/sessions`, warm standby: `startup_s`", e2e["warm"]["startup"]),
            ("`POST /api/sessions`, warm standby: client", e2e["warm"]["post"]),
            ("`POST /api/sessions`, no standby (cold): `startup_s`", e2e["cold"]["startup"]),
        ]
        if "before" in res:
            rows.append(
                (f"`POST /api/sessions`, warm standby, before ({rev}): `startup_s`",
                 res["before"]["warm"]["startup"])
            )  # fmt: skip
        for what, st in rows:
            print(f"| {load} | {what} | {st['n']} | {st['median_s']:.3f} | {st['max_s']:.3f} |")
    print("\nRatios (median / max):")
    for res in results:
        comp, e2e = res["component"], res["e2e"]
        new = e2e["warm"]["startup"]
        line = (
            f"- {res['load']}: recorder old/new "
            f"{_ratio(comp['old']['median_s'], comp['new']['median_s'])} / "
            f"{_ratio(comp['old']['max_s'], comp['new']['max_s'])}; session cold/warm "
            f"{_ratio(e2e['cold']['startup']['median_s'], new['median_s'])} / "
            f"{_ratio(e2e['cold']['startup']['max_s'], new['max_s'])}"
        )
        if "before" in res:
            old = res["before"]["warm"]["startup"]
            line += (
                f"; session before/now {_ratio(old['median_s'], new['median_s'])} / "
                f"{_ratio(old['max_s'], new['max_s'])}"
            )
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--load", choices=("both", "idle", "stress"), default="both",
                    help="idle, beside stress-ng --cpu 2, or both (default)")  # fmt: skip
    ap.add_argument("--repeat", type=int, default=5, help="recorders and warm sessions per case")
    ap.add_argument("--cold", type=int, default=2, help="sessions without a standby")
    ap.add_argument("--lead", type=float, default=5.0,
                    help="least seconds between a writer's creation and its use")  # fmt: skip
    ap.add_argument("--before", default="25a217f~1",
                    help="commit whose warm sessions run too ('none': skip)")  # fmt: skip
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(end_to_end(args.repeat, args.cold)))
        return
    rev = None if args.before.lower() == "none" else args.before
    loads = ("idle", "stress") if args.load == "both" else (args.load,)
    print(f"{os.cpu_count()} CPUs; load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        old_src = _extract(rev, Path(tmp) / "before") if rev is not None else None
        for load in loads:
            stress = _start_stress() if load == "stress" else None
            try:
                t0 = time.perf_counter()
                res: dict[str, Any] = {"load": load, "loadavg": os.getloadavg()}
                print(f"[{load}] component ...", flush=True)
                res["component"] = component(Path(tmp), args.repeat, args.lead)
                print(f"[{load}] end to end ...", flush=True)
                res["e2e"] = _child(["--repeat", str(args.repeat), "--cold", str(args.cold)],
                                    None)  # fmt: skip
                if old_src is not None:
                    print(f"[{load}] end to end, before ({rev}) ...", flush=True)
                    res["before"] = _child(["--repeat", str(args.repeat), "--cold", "0"],
                                           old_src)  # fmt: skip
                res["wall_s"] = round(time.perf_counter() - t0, 1)
                results.append(res)
            finally:
                if stress is not None:
                    _stop_stress(stress)
    print(f"load after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    _print_table(results, rev)
    for res in results:
        print(f"\n[{res['load']}] {res['wall_s']:.0f} s; sessions:")
        for case in ("warm", "cold"):
            for x in res["e2e"][case]["sessions"]:
                print(f"  {case}: {x}")
        for x in res.get("before", {}).get("warm", {}).get("sessions", []):
            print(f"  before: {x}")
    if args.json:
        print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
