"""Simulated time: how fast the loop runs on a simulated device's time, idle and with both
cores busy, and that the load changes nothing but the speed.

Run: ``.venv/bin/python benchmarks/bench_simtime.py`` (``--duration 5`` for a quick look,
``--json`` for machine-readable output, ``--no-stress`` without the loaded half).

For each device — the in-process virtual exoskeleton, the pty virtual device
(``imrac virtual-device --pty``, another process, the real serial driver) and, when
``make -C firmware`` has built it, the real firmware in simavr (``virtual-device --firmware``) —
``imrac run --controller imrac-zn --duration D --seed 1 --record DB --json`` runs once on an idle
machine and once beside ``stress-ng --cpu 2`` (Debian's; both cores kept busy).  Reported per
run: simulated seconds per wall second, faults, stale periods, and whether the recorded samples
are bit-identical to the idle run's (they must be: the plant waits for the host).  For contrast
the in-process device also runs on wall time (``--clock wall``) beside the same load: there the
plant runs on while the host is descheduled, and the link timeout may fire.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import sqlite3  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ELF = ROOT / "firmware" / "build" / "imrac_exo.elf"
IMRAC = [sys.executable, "-m", "imrac"]


@contextmanager
def _device(variant: str) -> Iterator[str]:
    if variant == "virtual":
        yield "virtual"
        return
    extra = ["--firmware", str(ELF)] if variant == "firmware" else []
    proc = subprocess.Popen(
        [*IMRAC, "virtual-device", "--pty", "--seed", "1", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    if not line.startswith("/dev/"):
        proc.kill()
        raise RuntimeError(f"virtual-device {variant}: {proc.communicate()[1][-500:]}")
    try:
        yield f"serial:{line}"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=30)


def _samples(db: Path) -> list[tuple[Any, ...]]:
    con = sqlite3.connect(db)
    try:
        return [r[1:] for r in con.execute("SELECT * FROM samples ORDER BY k")]
    finally:
        con.close()


def run(variant: str, duration: float, clock: str, workdir: Path, tag: str) -> dict[str, Any]:
    """One ``imrac run`` on ``variant``; its speed, outcome and record."""
    db = workdir / f"{variant}-{clock}-{tag}.db"
    seed = ["--seed", "1"] if variant == "virtual" else []
    with _device(variant) as device:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [*IMRAC, "run", "--device", device, "--controller", "imrac-zn", "--duration",
             f"{duration:g}", "--clock", clock, "--record", str(db), "--json", *seed],
            capture_output=True, text=True, timeout=duration * 60 + 300,
        )  # fmt: skip
        wall = time.perf_counter() - t0
    if not proc.stdout.strip():
        raise RuntimeError(f"imrac run {variant}: {proc.stderr.strip()[-500:]}")
    rep = json.loads(proc.stdout)
    return {
        "variant": variant, "clock": rep["clock"], "load": tag, "wall_s": wall,
        "simulated_s": rep["duration_s"], "speed": rep["duration_s"] / wall,
        "final_state": rep["final_state"], "faults": [f["cause"] for f in rep["faults"]],
        "stale": rep["stale_periods"], "samples": _samples(db),
    }  # fmt: skip


@contextmanager
def _stress(on: bool) -> Iterator[None]:
    if not on:
        yield
        return
    exe = shutil.which("stress-ng")
    if exe is None:
        raise RuntimeError("stress-ng is not installed (apt-get install stress-ng)")
    proc = subprocess.Popen([exe, "--cpu", "2", "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(1.0)
    try:
        yield
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="simulated s per run")
    ap.add_argument("--no-stress", action="store_true", help="idle runs only")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    variants = ["virtual", "pty"] + (["firmware"] if ELF.is_file() else [])
    print(f"{os.cpu_count()} CPUs; load before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if "firmware" not in variants:
        print(f"(no {ELF}: make -C firmware for the firmware-in-the-loop rows)")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for loaded in (False,) if args.no_stress else (False, True):
            tag = "stress-ng --cpu 2" if loaded else "idle"
            with _stress(loaded):
                for v in variants:
                    print(f"running {v} on device time, {tag} ...", flush=True)
                    rows.append(run(v, args.duration, "device", work, tag))
                if loaded:
                    print(f"running virtual on wall time, {tag} ...", flush=True)
                    rows.append(run("virtual", args.duration, "wall", work, tag))
    idle = {r["variant"]: r["samples"] for r in rows if r["load"] == "idle"}
    print(f"\nimrac run --controller imrac-zn --duration {args.duration:g} (simulated s)")
    print(f"{'device':<9} {'clock':<7} {'load':<18} {'wall s':>7} {'sim/wall':>8} "
          f"{'stale':>6} {'same record':>11}  outcome")  # fmt: skip
    for r in rows:
        same = "-"
        if r["clock"] == "device" and r["load"] != "idle":
            same = "yes" if r["samples"] == idle[r["variant"]] else "NO"
        outcome = r["final_state"] + (f" ({r['faults'][0]})" if r["faults"] else "")
        print(f"{r['variant']:<9} {r['clock']:<7} {r['load']:<18} {r['wall_s']:>7.1f} "
              f"{r['speed']:>7.2f}x {r['stale']:>6} {same:>11}  {outcome}")  # fmt: skip
    for v in variants:
        pair = [r for r in rows if r["variant"] == v and r["clock"] == "device"]
        if len(pair) == 2:
            print(f"{v}: loaded/idle speed {pair[1]['speed'] / pair[0]['speed']:.2f}")
    bad = [r for r in rows if r["clock"] == "device" and r["final_state"] != "completed"]
    print("verdict: every device-time run completed" if not bad else
          f"verdict: FAILED, {len(bad)} device-time runs did not complete")  # fmt: skip
    if args.json:
        print(json.dumps([{k: v for k, v in r.items() if k != "samples"} for r in rows],
                         indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
