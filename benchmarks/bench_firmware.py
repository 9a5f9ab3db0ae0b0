"""The AVR firmware in simavr: size, encoder ISR cost, edge-rate limit, COMMAND/STATUS cost.

Run: ``.venv/bin/python benchmarks/bench_firmware.py`` (``--baseline COMMIT`` to compare with
another commit's firmware, default the last one before the lean UART/ISR rewrite; ``--no-baseline``
for the current firmware only; ``--json`` for machine-readable output)

Both firmwares are built with ``make -C firmware`` (the baseline's sketch files from ``git show``
into a temporary directory, same Makefile, flags and core) and run in the same harness
(``firmware/build/imrac_simavr``, lock-step, simulated cycles: nothing here depends on the host's
speed except the last figure).

1. Flash (.text + .data) and static RAM (.data + .bss), from ``avr-size -A``.
2. Cycles per encoder edge, per vector (INT0..INT5 for encoders 0-2, PCINT2 for encoder 3): mean
   and worst case from the harness's interrupt statistics (vector entry to ``reti``), over edges
   that do not overlap.
3. The highest edge rate the four encoders take together without losing a count: all four move
   the same number of steps per 1 ms period (so their edges coincide: the worst case), with a
   COMMAND every period; swept upwards until a count is off, then refined.  Reported as total
   edges per second (four encoders).
4. One COMMAND/STATUS pair against the 16,000 cycles of a 1 kHz period: CPU cycles, including
   every ISR (RX, UDRE, the core's timer), from the main loop's passes: a marker PC executed a
   fixed number of times per idle pass is counted (``--count-pc``) over windows with and without
   the pair, cost = window cycles - hits x (cycles per hit when idle), mean and worst of 60 pairs
   (one pair's figure is good to one idle pass, printed as the resolution; the mean is finer);
   the COMMAND's duty changes every time (all four motors rewritten); the latency from the
   COMMAND's last byte (17 x 176 cycles after the period's start: simavr counts a parity bit,
   176 cycles per byte at 1 Mbaud) to the first STATUS byte; and a 1 kHz COMMAND stream (1
   simulated second) answered in full or not.
5. Simulated-to-wall speed: simulated seconds per wall second over that stream (harness + this
   client, one core; best of three runs, as it depends on what else the machine is doing).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.firmware_build import (  # noqa: E402
    CYCLES_PER_MS,
    FIRMWARE_DIR,
    build_firmware,
)

from imrac.hw.avr import AvrHarness  # noqa: E402
from imrac.hw.protocol import Command, FrameReader, Heartbeat, Status, encode  # noqa: E402


def open_harness(elf: Path, **kw: Any) -> AvrHarness:
    """The firmware ``elf`` in the current harness (the baseline runs in the same one)."""
    return AvrHarness(elf, harness=build_firmware().harness, **kw)


BASELINE = "f7ca4e4"
"""The last commit with the Arduino-Serial / attachInterrupt firmware."""

PERIOD = CYCLES_PER_MS
BYTE_CYCLES = 176  # simavr 1.6 at 1 Mbaud, U2X, UBRR = 1 (it counts a parity bit)
SKETCH_FILES = ("imrac_exo.ino", "firmware_logic.h", "firmware_logic.cpp", "protocol.h")
SKETCH_FILES += ("protocol.cpp",)
ENCODER_VECTORS = {"INT0": 1, "INT1": 2, "INT2": 3, "INT3": 4, "INT4": 5, "INT5": 6, "PCINT2": 11}
# A PC executed a fixed number of times per idle main-loop pass (loop() is inlined into main).
LOOP_MARKERS = ("imrac_loop_pass", "_ZN14HardwareSerial9availableEv")


# ---- building ---------------------------------------------------------------------------------


def build_baseline(commit: str, workdir: Path) -> Path:
    """The firmware of ``commit``, built with the current Makefile into ``workdir``."""
    sketch = workdir / "imrac_exo"
    sketch.mkdir(parents=True)
    for name in SKETCH_FILES:
        src = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{commit}:firmware/imrac_exo/{name}"],
            capture_output=True,
            check=True,
        ).stdout
        (sketch / name).write_bytes(src)
    build = workdir / "build"
    elf = build / "imrac_exo.elf"
    make = ["make", "-s", "-C", str(FIRMWARE_DIR), f"SKETCH_DIR={sketch}", f"BUILD={build}"]
    subprocess.run([*make, str(elf)], capture_output=True, check=True)
    return elf


def symbols(elf: Path) -> dict[str, int]:
    out = subprocess.run(["avr-nm", str(elf)], capture_output=True, text=True, check=True)
    table = {}
    for line in out.stdout.splitlines():
        fields = line.split()
        if len(fields) == 3:
            table[fields[2]] = int(fields[0], 16)
    return table


def size(elf: Path) -> tuple[int, int]:
    out = subprocess.run(["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True)
    sec = {m[1]: int(m[2]) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out.stdout, re.M)}
    return sec[".text"] + sec[".data"], sec[".data"] + sec[".bss"]


# ---- measurements -----------------------------------------------------------------------------


def command(i: int) -> Command:
    """A COMMAND whose duty changes every period, as a controller's output does."""
    d = 40 + (i * 7) % 180
    return Command(duty=(d, 255 - d, d // 2, 200), direction=(0, 1, i % 2, 1), enable=True)


def encoder_isr_cycles(elf: Path) -> dict[str, tuple[float, int]]:
    """(mean, max) cycles per vector over isolated edges of every encoder, both directions."""
    with open_harness(elf, boot_ms=20) as h:
        pos = [0, 0, 0, 0]
        for target in ((50, 50, 50, 50), (-50, -50, -50, -50), (0, 0, 0, 0)):
            for k in range(4):  # one encoder at a time: no edge waits for another ISR
                end = list(pos)
                end[k] = target[k]
                h.tick(10 * PERIOD, start=pos, end=end)
                pos = end
        vectors: dict[str, Any] = h.stats()["vectors"]  # type: ignore[assignment]
    out = {}
    for name, v in ENCODER_VECTORS.items():
        s = vectors[str(v)]
        out[name] = (s["total_cycles"] / s["count"], s["max_cycles"])
    return out


def counts_ok(elf: Path, steps: int, periods: int = 20) -> bool:
    """All four encoders at ``steps`` per 1 ms period, a COMMAND every period: no count lost?"""
    reader = FrameReader()
    with open_harness(elf, boot_ms=20) as h:
        pos = 0
        for i in range(periods):
            nxt = pos + (steps if i < periods // 2 else -steps)
            h.tick(PERIOD, start=[pos] * 4, end=[nxt] * 4, data=encode(command(i), i + 1))
            pos = nxt
        got: list[Any] = []
        for i in range(12):  # a HEARTBEAT once the COMMANDs' STATUS frames are out
            r = h.tick(PERIOD, data=encode(Heartbeat(), 1000 + i) if i == 6 else b"")
            got += reader.feed(r.data)
    last = [g.message for g in got if isinstance(getattr(g, "message", None), Status)]
    return bool(last) and last[-1].counts == (pos,) * 4


def max_edge_rate(elf: Path) -> tuple[int, int]:
    """(highest steps per ms per encoder with no loss, the first rate that lost counts)."""
    steps, good = 8, 0
    while steps <= 4096 and counts_ok(elf, steps):
        good, steps = steps, steps * 2
    bad = steps
    while bad - good > 1:
        mid = (good + bad) // 2
        if counts_ok(elf, mid):
            good = mid
        else:
            bad = mid
    return good, bad


def loop_marker(elf: Path) -> int:
    table = symbols(elf)
    for name in LOOP_MARKERS:
        if name in table:
            return table[name]
    raise RuntimeError(f"no loop marker in {elf}")


def pair_cost(elf: Path, pairs: int = 60, window: int = 4) -> dict[str, float]:
    """CPU cycles per COMMAND/STATUS pair (incl. ISRs) and latency, from idle-pass counts."""
    reader = FrameReader()
    busy, idle_hits, idle_cycles, latency, answered = [], 0, 0, [], 0
    with open_harness(elf, boot_ms=20, count_pc=loop_marker(elf)) as h:
        for i in range(3):  # settle: a COMMAND applied, the watchdog fresh
            reader.feed(h.tick(PERIOD, data=encode(command(i), i + 1)).data)
        for _ in range(window):
            reader.feed(h.tick(PERIOD).data)
        seq = 100
        for i in range(pairs):
            seq += 1
            frame = encode(command(i), seq)
            replies = [h.tick(PERIOD, data=frame)] + [h.tick(PERIOD) for _ in range(window - 1)]
            idle = [h.tick(PERIOD) for _ in range(window)]
            answered += sum(
                1
                for r in replies
                for g in reader.feed(r.data)
                if isinstance(getattr(g, "message", None), Status) and g.message.ack_seq == seq
            )
            idle_hits += sum(r.pc_hits for r in idle)
            idle_cycles += window * PERIOD
            busy.append(sum(r.pc_hits for r in replies))
            first = replies[0].first_tx_cycle
            if first is not None:
                latency.append(first - len(frame) * BYTE_CYCLES)
    per_hit = idle_cycles / idle_hits
    costs = [window * PERIOD - hits * per_hit for hits in busy]
    return {
        "cycles": sum(costs) / len(costs),
        "cycles_max": max(costs),
        "resolution": per_hit,
        "latency": sum(latency) / len(latency) if latency else float("nan"),
        "answered": answered / pairs,
    }


def stream(elf: Path, periods: int = 1000, per: int = PERIOD) -> tuple[int, int, float]:
    """A COMMAND every ``per`` cycles for ``periods`` periods, encoders moving 10 steps/ms:
    (STATUS frames acknowledging them, COMMANDs sent, simulated s per wall s)."""
    reader = FrameReader()
    acked: set[int] = set()
    with open_harness(elf, boot_ms=20) as h:
        t0, c0 = time.perf_counter(), h.tick(per).cycle
        pos = 0
        for i in range(periods):
            nxt = pos + (10 if (i // 100) % 2 == 0 else -10)
            r = h.tick(per, start=[pos] * 4, end=[nxt] * 4, data=encode(command(i), i + 1))
            pos = nxt
            acked.update(g.message.ack_seq for g in reader.feed(r.data) if _is_status(g))
        for _ in range(5):
            r = h.tick(per)
            acked.update(g.message.ack_seq for g in reader.feed(r.data) if _is_status(g))
        wall = time.perf_counter() - t0
        sim = (r.cycle - c0) / (CYCLES_PER_MS * 1000)
    return len(acked & set(range(1, periods + 1))), periods, sim / wall


def _is_status(g: object) -> bool:
    return isinstance(getattr(g, "message", None), Status)


# ---- report -----------------------------------------------------------------------------------


def measure(elf: Path, progress: Callable[[str], None]) -> dict[str, Any]:
    progress("size")
    flash, ram = size(elf)
    progress("encoder ISRs")
    isr = encoder_isr_cycles(elf)
    progress("edge-rate sweep")
    good, bad = max_edge_rate(elf)
    progress("COMMAND/STATUS pair")
    pair = pair_cost(elf)
    progress("1 kHz stream (three times: the wall-clock figure is the best)")
    runs = [stream(elf) for _ in range(3)]
    answered, sent = runs[0][0], runs[0][1]
    speed = max(r[2] for r in runs)
    return {
        "flash_bytes": flash,
        "ram_bytes": ram,
        "encoder_isr_cycles": {k: {"mean": m, "max": x} for k, (m, x) in isr.items()},
        "encoder_isr_max": max(x for _, x in isr.values()),
        "max_steps_per_ms_per_encoder": good,
        "first_lossy_steps_per_ms": bad,
        "max_edges_per_s_four_encoders": 4 * good * 1000,
        "pair_cycles": pair["cycles"],
        "pair_cycles_max": pair["cycles_max"],
        "pair_resolution_cycles": pair["resolution"],
        "pair_latency_cycles": pair["latency"],
        "pair_answered": pair["answered"],
        "stream_1khz_answered": answered,
        "stream_1khz_sent": sent,
        "sim_s_per_wall_s": speed,
    }


ROWS = (
    ("flash (B, budget 16,384)", "flash_bytes", "{:,.0f}", True),
    ("static RAM (B, budget 1,024)", "ram_bytes", "{:,.0f}", True),
    ("encoder ISR, worst (cycles)", "encoder_isr_max", "{:,.0f}", True),
    ("edges/s, 4 encoders, no loss", "max_edges_per_s_four_encoders", "{:,.0f}", False),
    ("pair CPU cycles (of 16,000)", "pair_cycles", "{:,.0f}", True),
    ("pair CPU cycles, worst", "pair_cycles_max", "{:,.0f}", True),
    ("  (resolution: one idle pass)", "pair_resolution_cycles", "{:,.0f}", True),
    ("last COMMAND byte -> STATUS", "pair_latency_cycles", "{:,.0f}", True),
    ("1 kHz stream answered (of 1,000)", "stream_1khz_answered", "{:,.0f}", False),
    ("simulated s per wall s", "sim_s_per_wall_s", "{:.2f}", False),
)


def table(cur: dict[str, Any], base: dict[str, Any] | None) -> str:
    lines = []
    if base is None:
        lines.append(f"{'':34} {'current':>12}")
        for label, key, fmt, _ in ROWS:
            lines.append(f"{label:34} {fmt.format(cur[key]):>12}")
    else:
        lines.append(f"{'':34} {'baseline':>12} {'current':>12} {'ratio':>8}")
        for label, key, fmt, lower_better in ROWS:
            b, c = base[key], cur[key]
            if not b or not c:
                ratio = "-"
            else:
                ratio = f"{(b / c if lower_better else c / b):.2f}x"
            lines.append(f"{label:34} {fmt.format(b):>12} {fmt.format(c):>12} {ratio:>8}")
        lines.append("ratio: how many times better the current firmware is (>1 = better)")
    lines.append("")
    lines.append("encoder ISR cycles by vector, mean / max:")
    for name in ENCODER_VECTORS:
        c = cur["encoder_isr_cycles"][name]
        cell = f"{c['mean']:.0f} / {c['max']}"
        if base is not None:
            b = base["encoder_isr_cycles"][name]
            cell = f"{b['mean']:.0f} / {b['max']}  ->  " + cell
        lines.append(f"  {name:8} {cell}")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help="commit to compare with")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    def progress(what: str) -> None:
        print(f"  ... {what}", file=sys.stderr, flush=True)

    current = build_firmware().elf
    print(f"current firmware: {current}", file=sys.stderr)
    cur = measure(current, progress)
    base = None
    if not args.no_baseline:
        with tempfile.TemporaryDirectory() as tmp:
            print(f"baseline firmware: {args.baseline}", file=sys.stderr)
            base = measure(build_baseline(args.baseline, Path(tmp)), progress)
    if args.json:
        print(json.dumps({"current": cur, "baseline": base}, indent=2))
    else:
        print(table(cur, base))


if __name__ == "__main__":
    main()
