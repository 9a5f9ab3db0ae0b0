"""Real-time runtime: wire codec cost, and the 1 kHz loop over a pty, in-process and the relay.

Run: ``.venv/bin/python benchmarks/bench_runtime.py`` (``--duration 5`` for a quick smoke test,
``--fifo`` to repeat every loop run under ``SCHED_FIFO``, ``--json`` for machine-readable output)

1. Codec: ``encode`` and ``decode`` of one COMMAND and one STATUS frame with the Python codec
   (``imrac.hw.protocol``; median of several ``timeit`` repeats), and, if ``g++`` is on the
   PATH, the C++ twin (``firmware/imrac_exo/protocol.cpp``, built with ``-O2`` into a temporary
   directory with a small timing driver; host CPU, not the AVR).  Target: encode + decode
   <= 10 us per frame (Python).
2. The loop: ``imrac run --controller imrac-zn --rate 1000 --duration D --clock wall --json``
   (real time: ``benchmarks/bench_simtime.py`` measures the simulated-time runs) as a subprocess
   against (a) ``--device virtual`` (the exoskeleton simulated in the same process), (b)
   ``imrac virtual-device --pty --clock wall`` in another process, through the real serial
   driver, and (c)
   the same pty behind ``imrac relay`` over TCP on localhost.  The device and relay processes
   are stopped with SIGTERM afterwards.  Targets: p99 period error <= 200 us and no missed
   deadline, on an otherwise idle machine (the load average is printed before and after).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import timeit  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

from imrac.hw.protocol import Command, FrameReader, Status, decode, encode  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FIRMWARE = ROOT / "firmware" / "imrac_exo"
CODEC_TARGET_US = 10.0
PERIOD_P99_TARGET_US = 200.0
FIFO_PRIORITY = 50

COMMAND = Command((37, 200, 0, 255), (0, 1, 0, 1), True)
STATUS = Status(
    123_456_789, 4242, 0x0001, (1234, -56_789, 300_000, -4), (37, 200, 0, 255), (0, 1, 0, 1)
)


# ------------------------------------------------------------------------------ codec


def _median_us(stmt: str, env: dict[str, Any], number: int, repeat: int) -> float:
    times = timeit.repeat(stmt, globals=env, number=number, repeat=repeat)
    return statistics.median(times) / number * 1e6


def codec_python(number: int = 20_000, repeat: int = 7) -> dict[str, dict[str, float]]:
    """Python codec, us per frame: encode, decode, and FrameReader.feed (the host's path)."""
    out = {}
    for name, msg in (("COMMAND", COMMAND), ("STATUS", STATUS)):
        frame = encode(msg, 4242)
        assert decode(frame).message == msg
        env = {"encode": encode, "decode": decode, "msg": msg, "frame": frame}
        env["reader"] = FrameReader()
        enc = _median_us("encode(msg, 4242)", env, number, repeat)
        dec = _median_us("decode(frame)", env, number, repeat)
        feed = _median_us("reader.feed(frame)", env, number, repeat)
        out[name] = {"bytes": len(frame), "encode_us": enc, "decode_us": dec, "feed_us": feed}
    return out


_CPP_DRIVER = r"""
#include "protocol.h"
#include <algorithm>
#include <chrono>
#include <cstdio>
using namespace imrac::proto;
static volatile unsigned long sink;
static double median(double* v, int n) { std::sort(v, v + n); return v[n / 2]; }
static void bench(const char* name, Message msg, long n) {
  uint8_t buf[MAX_WIRE_LEN];
  size_t len = encode(msg, buf, sizeof buf);
  Message out;
  if (len == 0 || decode(buf, len, &out) != ERR_NONE) { std::printf("%s FAIL\n", name); return; }
  double enc[7], dec[7];
  for (int r = 0; r < 7; ++r) {
    auto t0 = std::chrono::steady_clock::now();
    for (long i = 0; i < n; ++i) {
      msg.seq = (uint16_t)i;
      sink += encode(msg, buf, sizeof buf);
    }
    auto t1 = std::chrono::steady_clock::now();
    for (long i = 0; i < n; ++i) { sink += decode(buf, len, &out) + out.seq; }
    auto t2 = std::chrono::steady_clock::now();
    enc[r] = std::chrono::duration<double, std::micro>(t1 - t0).count() / n;
    dec[r] = std::chrono::duration<double, std::micro>(t2 - t1).count() / n;
  }
  std::printf("%s %d %.5f %.5f\n", name, (int)len, median(enc, 7), median(dec, 7));
}
int main() {
  Message c = Message();
  c.type = MSG_COMMAND;
  const uint8_t duty[4] = {37, 200, 0, 255};
  for (int j = 0; j < 4; ++j) {
    c.command.motor[j].duty = duty[j];
    c.command.motor[j].direction = j & 1;
  }
  c.command.flags = CMD_FLAG_ENABLE;
  Message s = Message();
  s.type = MSG_STATUS;
  s.status.t_us = 123456789u; s.status.ack_seq = 4242; s.status.faults = FAULT_WATCHDOG;
  const int32_t counts[4] = {1234, -56789, 300000, -4};
  for (int j = 0; j < 4; ++j) {
    s.status.counts[j] = counts[j];
    s.status.applied[j].duty = duty[j]; s.status.applied[j].direction = j & 1;
  }
  bench("COMMAND", c, 2000000);
  bench("STATUS", s, 1000000);
  return 0;
}
"""


def codec_cpp() -> dict[str, Any]:
    """The C++ codec on the host CPU (g++ -O2), or why it was skipped."""
    gxx = shutil.which("g++")
    if gxx is None:
        return {"skipped": "g++ not found"}
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "bench_protocol.cpp"
        exe = Path(tmp) / "bench_protocol"
        src.write_text(_CPP_DRIVER)
        cmd = [
            gxx,
            "-O2",
            "-std=c++11",
            f"-I{FIRMWARE}",
            str(src),
            str(FIRMWARE / "protocol.cpp"),
            "-o",
            str(exe),
        ]
        build = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if build.returncode != 0:
            return {"skipped": f"build failed: {build.stderr.strip()[:300]}"}
        run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=120)
    out: dict[str, Any] = {"compiler": f"{gxx} -O2"}
    for line in run.stdout.splitlines():
        name, nbytes, enc, dec = line.split()
        out[name] = {"bytes": int(nbytes), "encode_us": float(enc), "decode_us": float(dec)}
    return out


# ------------------------------------------------------------------------------- loop


def _imrac() -> list[str]:
    exe = Path(sys.executable).with_name("imrac")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "imrac"]


def _fifo(priority: int) -> Any:
    def pre() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    return pre


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _first_line(proc: subprocess.Popen[str], what: str, timeout_s: float = 60.0) -> str:
    import select

    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    line = proc.stdout.readline().strip() if ready else ""
    if not line:
        proc.kill()
        _, err = proc.communicate()
        raise RuntimeError(f"{what} printed nothing: {err.strip()[-500:]}")
    return line


def _stop(proc: subprocess.Popen[str]) -> tuple[float, str]:
    """SIGTERM, reap; the process's CPU seconds and the end of its stderr."""
    before = _children_cpu_s()
    proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return _children_cpu_s() - before, (err or "").strip()[-1000:]


def run_loop(
    variant: str,
    duration: float,
    rate: float,
    controller: str,
    fifo: bool,
) -> dict[str, Any]:
    """One ``imrac run`` on ``variant`` (virtual | pty | relay); its report and CPU use."""
    helpers: list[tuple[str, subprocess.Popen[str]]] = []
    pre_run = _fifo(FIFO_PRIORITY) if fifo else None
    # The device and the relay one step below the loop: they must not preempt it.
    pre_helper = _fifo(FIFO_PRIORITY - 1) if fifo else None
    try:
        if variant == "virtual":
            device = "virtual"
        else:
            vd = subprocess.Popen(
                [*_imrac(), "virtual-device", "--pty", "--clock", "wall"],
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                preexec_fn=pre_helper,
            )
            helpers.append(("device", vd))
            pty = _first_line(vd, "imrac virtual-device --pty")
            device = f"serial:{pty}"
            if variant == "relay":
                relay = subprocess.Popen(
                    [
                        *_imrac(),
                        "relay",
                        "--serial",
                        pty,
                        "--listen",
                        "127.0.0.1:0",
                    ],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    preexec_fn=pre_helper,
                )
                helpers.append(("relay", relay))
                device = "tcp://" + _first_line(relay, "imrac relay")
        cmd = [
            *_imrac(),
            "run",
            "--device",
            device,
            "--family",
            "amiri2023",
            "--controller",
            controller,
            "--rate",
            f"{rate:g}",
            "--duration",
            f"{duration:g}",
            # Real-time behaviour is what this measures: the virtual leg in wall time (a
            # simulated device would otherwise run the loop on its own time).
            "--clock",
            "wall",
            "--json",
        ]
        before = _children_cpu_s()
        t0 = time.perf_counter()
        proc = subprocess.run(
            cmd, capture_output=True, text=True, preexec_fn=pre_run, timeout=duration * 3 + 120
        )
        wall = time.perf_counter() - t0
        run_cpu = _children_cpu_s() - before
        if not proc.stdout.strip():
            raise RuntimeError(f"imrac run ({variant}) failed: {proc.stderr.strip()[-500:]}")
        report = json.loads(proc.stdout)
    finally:
        cpu, logs = {}, {}
        # The relay first (it holds the pty), then the device.
        for name, h in reversed(helpers):
            cpu[name], logs[name] = _stop(h)
    out = {
        k: report[k]
        for k in (
            "samples",
            "missed_deadlines",
            "period_error_us",
            "latency_us",
            "final_state",
            "stale_periods",
            "rx_errors",
        )
    }
    out["faults"] = [f["cause"] for f in report["faults"]]
    out["variant"] = variant + (" FIFO" if fifo else "")
    out["device"] = report["device"]
    # CPU share of one core over the run (the run's includes start-up: imports, reference).
    out["cpu_run_s"] = run_cpu
    out["wall_run_s"] = wall
    out.update({f"cpu_{k}_s": v for k, v in cpu.items()})
    out["stderr"] = {"run": proc.stderr.strip()[-1000:], **logs}
    return out


# ----------------------------------------------------------------------------- verdict


def _num(x: float | None, width: int, digits: int) -> str:
    """Right-aligned number; ``-`` for a missing one (no samples: JSON null)."""
    return f"{'-':>{width}}" if x is None else f"{x:>{width}.{digits}f}"


def _verdict_max(value: float | None, target: float, unit: str) -> str:
    if value is None:
        return "NOT met: no measurement (the run produced no periods)"
    if value <= target:
        return f"met ({value:.1f} {unit} <= {target:g} {unit})"
    return f"NOT met: {value:.1f} {unit}, {value / target:.1f}x the target {target:g} {unit}"


def _verdict_missed(missed: int, samples: int) -> str:
    if samples == 0:
        return "NOT met: no periods ran"
    if missed == 0:
        return "met (0 missed)"
    return f"NOT met: {missed} missed of {samples} ({100 * missed / max(samples, 1):.2f} %)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="s per loop run (default 60)")
    ap.add_argument("--rate", type=float, default=1000.0, help="Hz")
    ap.add_argument("--controller", default="imrac-zn")
    ap.add_argument(
        "--variants", default="virtual,pty,relay", help="comma-separated: virtual, pty, relay"
    )
    ap.add_argument(
        "--fifo",
        action="store_true",
        help=f"also run every variant under SCHED_FIFO {FIFO_PRIORITY} (needs root "
        "or CAP_SYS_NICE)",
    )
    ap.add_argument("--no-cpp", action="store_true", help="skip the C++ codec")
    ap.add_argument("--json", action="store_true", help="print one JSON object at the end")
    args = ap.parse_args()
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    for v in variants:
        if v not in ("virtual", "pty", "relay"):
            ap.error(f"unknown variant {v!r}")

    result: dict[str, Any] = {"cpus": os.cpu_count(), "load_before": os.getloadavg()}
    print(
        f"{os.cpu_count()} CPUs; load average before: "
        + " ".join(f"{x:.2f}" for x in result["load_before"])
    )

    # 1. Codec.
    py = codec_python()
    result["codec_python"] = py
    cpp = {"skipped": "--no-cpp"} if args.no_cpp else codec_cpp()
    result["codec_cpp"] = cpp
    print("\ncodec, us per frame (median of 7 repeats)")
    print(
        f"{'frame':<8} {'bytes':>5} {'py enc':>7} {'py dec':>7} {'py e+d':>7} {'py feed':>8}"
        f" {'C++ enc':>8} {'C++ dec':>8} {'py/C++':>7}"
    )
    for name, r in py.items():
        rt = r["encode_us"] + r["decode_us"]
        c = cpp.get(name)
        cpp_cols = (
            (
                f" {c['encode_us']:>8.3f} {c['decode_us']:>8.3f}"
                f" {rt / (c['encode_us'] + c['decode_us']):>6.0f}x"
            )
            if c
            else ""
        )
        print(
            f"{name:<8} {r['bytes']:>5} {r['encode_us']:>7.2f} {r['decode_us']:>7.2f} "
            f"{rt:>7.2f} {r['feed_us']:>8.2f}{cpp_cols}"
        )
    if "skipped" in cpp:
        print(f"C++ codec skipped: {cpp['skipped']}")
    for name, r in py.items():
        rt = r["encode_us"] + r["decode_us"]
        print(
            f"target encode+decode <= {CODEC_TARGET_US:g} us, {name}: "
            + _verdict_max(rt, CODEC_TARGET_US, "us")
        )

    # 2. The loop.
    runs = []
    for fifo in (False, True) if args.fifo else (False,):
        for v in variants:
            label = v + (" FIFO" if fifo else "")
            print(f"\nrunning {label}: {args.duration:g} s at {args.rate:g} Hz ...", flush=True)
            runs.append(run_loop(v, args.duration, args.rate, args.controller, fifo))
    result["loop"] = runs
    result["load_after"] = os.getloadavg()
    print(
        f"\nloop: imrac run --controller {args.controller} --rate {args.rate:g} "
        f"--duration {args.duration:g}; us; CPU = share of one core over the run"
    )
    print(
        f"{'variant':<13} {'samples':>7} {'missed':>6} {'perr p50':>8} {'p99':>7} {'max':>8} "
        f"{'rtt p50':>8} {'p99':>7} {'max':>8} {'stale':>6} {'CPU run':>7} {'CPU dev':>7} "
        f"{'state':<10}"
    )
    for r in runs:
        pe, lat = r["period_error_us"], r["latency_us"]
        dev_cpu = r.get("cpu_device_s", 0.0) + r.get("cpu_relay_s", 0.0)
        dev = f"{100 * dev_cpu / r['wall_run_s']:>6.0f}%" if "cpu_device_s" in r else f"{'-':>7}"
        print(
            f"{r['variant']:<13} {r['samples']:>7} {r['missed_deadlines']:>6} "
            f"{_num(pe['p50'], 8, 1)} {_num(pe['p99'], 7, 1)} {_num(pe['max'], 8, 0)} "
            f"{_num(lat['p50'], 8, 0)} {_num(lat['p99'], 7, 0)} {_num(lat['max'], 8, 0)} "
            f"{r['stale_periods']:>6} "
            f"{100 * r['cpu_run_s'] / r['wall_run_s']:>6.0f}% {dev} {r['final_state']:<10}"
        )
    print("load average after: " + " ".join(f"{x:.2f}" for x in result["load_after"]))
    for r in runs:
        print(
            f"{r['variant']:<13} p99 period error: "
            + _verdict_max(r["period_error_us"]["p99"], PERIOD_P99_TARGET_US, "us")
            + "; deadlines: "
            + _verdict_missed(r["missed_deadlines"], r["samples"])
        )
        for cause in r["faults"]:
            print(f"{'':<13} fault: {cause}")
    if args.json:
        print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
