"""Start-up time of the command line and of ``import imrac`` (issue #17).

Run: ``.venv/bin/python benchmarks/bench_cli_startup.py`` (``--src DIR``, repeatable, to time
other source trees side by side, e.g. ``--src /path/to/main/src --src src``; ``--baseline REV``
to add the ``src`` of a git revision, exported with ``git archive`` into a temporary
directory; ``--runs N``; ``--json`` for machine-readable output)

Each figure is the median wall time of ``--runs`` fresh processes of this interpreter with
``PYTHONPATH`` set to the source tree: ``python -c pass`` (the interpreter alone, the
reference), ``python -c "import imrac"``, ``python -m imrac --help`` and ``python -m imrac X
--help`` for every sub-command (nested ones too: ``experiment gait``, ``user add``), as the
tree's own parser lists them.  The runs are interleaved (one of each command and tree per
round), so a change in the machine's load reaches every column alike; one warm-up round first
(bytecode caches written).  Ratios are to ``python -c pass`` of the same rounds.  The CPU time
(user + system, of the child process) is reported beside the wall time: on a loaded machine it
is the steadier figure.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

# Prints the sub-commands of `imrac` as the tree's parser has them, nested ones as "a b".
_LIST = """
import argparse
from imrac.cli import build_parser

def walk(p, prefix):
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                print(" ".join([*prefix, name]))
                walk(sp, [*prefix, name])

walk(build_parser(), [])
"""


def _env(src: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(src)
    return env


def sub_commands(src: Path) -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", _LIST], capture_output=True, text=True, check=True,
        env=_env(src),
    )  # fmt: skip
    return [line for line in out.stdout.splitlines() if line.strip()]


def _cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _once(argv: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one process."""
    c0, t0 = _cpu(), time.perf_counter()
    r = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
    dt, dc = time.perf_counter() - t0, _cpu() - c0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {r.stderr.decode()[-500:]}")
    return dt, dc


def measure(srcs: list[Path], runs: int) -> dict[str, Any]:
    load_start = list(os.getloadavg())
    listed = [sub_commands(s) for s in srcs]
    common = [c for c in listed[-1] if all(c in cmds for cmds in listed)]
    cases: list[tuple[str, list[str]]] = [
        ("import imrac", ["-c", "import imrac"]),
        ("imrac --help", ["-m", "imrac", "--help"]),
        *((f"imrac {c} --help", ["-m", "imrac", *c.split(), "--help"]) for c in common),
    ]
    times: dict[str, list[list[tuple[float, float]]]] = {n: [[] for _ in srcs] for n, _ in cases}
    base: list[tuple[float, float]] = []
    for rnd in range(runs + 1):  # round 0: warm-up, not kept
        base_t = _once([sys.executable, "-c", "pass"], _env(srcs[0]))
        if rnd:
            base.append(base_t)
        for name, argv in cases:
            for i, src in enumerate(srcs):
                t = _once([sys.executable, *argv], _env(src))
                if rnd:
                    times[name][i].append(t)
    ref = statistics.median(w for w, _ in base)
    ref_cpu = statistics.median(c for _, c in base)
    rows = []
    for name, _ in cases:
        medians = [statistics.median(w for w, _ in ts) for ts in times[name]]
        cpu = [statistics.median(c for _, c in ts) for ts in times[name]]
        rows.append({"command": name, "seconds": medians, "ratio": [m / ref for m in medians],
                     "cpu_seconds": cpu, "cpu_ratio": [c / ref_cpu for c in cpu]})  # fmt: skip
    helps = [r for r in rows if r["command"].endswith("--help")]
    worst = [max(r["seconds"][i] for r in helps) for i in range(len(srcs))]
    return {
        "python": sys.version.split()[0],
        "cpus": os.cpu_count(),
        "load_average_start": load_start,
        "load_average": list(os.getloadavg()),
        "runs": runs,
        "srcs": [str(s) for s in srcs],
        "python_c_pass_s": ref,
        "python_c_pass_cpu_s": ref_cpu,
        "rows": rows,
        "worst_help_s": worst,
        "not_in_every_tree": sorted({c for cmds in listed for c in cmds} - set(common)),
    }


def _print(res: dict[str, Any], labels: list[str]) -> None:
    print(f"python {res['python']}, {res['cpus']} CPUs, load average "
          f"{res['load_average_start'][0]:.1f} at the start, {res['load_average'][0]:.1f} at the "
          f"end; median of {res['runs']} runs")  # fmt: skip
    print(f"python -c pass: {res['python_c_pass_s']:.3f} s wall, "
          f"{res['python_c_pass_cpu_s']:.3f} s CPU\n")  # fmt: skip
    title = "wall s (x pass), CPU s (x pass)"
    width = max(len(title), *(len(r["command"]) for r in res["rows"]))
    head = f"{title:<{width}}" + "".join(f" | {lab:>29}" for lab in labels)
    print(head)
    print("-" * len(head))
    for r in res["rows"]:
        cells = "".join(
            f" | {s:6.3f} ({q:5.1f}x) {c:6.3f} ({cq:5.1f}x)"
            for s, q, c, cq in zip(r["seconds"], r["ratio"], r["cpu_seconds"], r["cpu_ratio"],
                                   strict=True)
        )  # fmt: skip
        print(f"{r['command']:<{width}}{cells}")
    print(f"{'worst --help (wall)':<{width}}" + "".join(
        f" | {w:6.3f} {'':22}" for w in res["worst_help_s"]))  # fmt: skip
    if res["not_in_every_tree"]:
        print(f"\nnot in every tree (not timed): {', '.join(res['not_in_every_tree'])}")


def _export(rev: str, into: Path) -> Path:
    """``src`` of git revision ``rev``, written under ``into``."""
    archive = into / "src.tar"
    with archive.open("wb") as fh:
        subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], stdout=fh, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into / "src"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", action="append", type=Path, help="source tree (repeatable)")
    ap.add_argument("--baseline", metavar="REV", help="also time the src of this git revision")
    ap.add_argument("--runs", type=int, default=11)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        srcs = [p.resolve() for p in (args.src or [])]
        labels = [str(p) for p in srcs]
        if args.baseline:
            srcs.insert(0, _export(args.baseline, Path(tmp)))
            labels.insert(0, args.baseline)
        if not args.src:
            srcs.append(ROOT / "src")
            labels.append("this tree")
        res = measure(srcs, args.runs)
    res["labels"] = labels
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        for i, lab in enumerate(labels):
            print(f"[{i + 1}] {lab}: {res['srcs'][i]}")
        _print(res, [f"[{i + 1}]" for i in range(len(labels))])
    return 0


if __name__ == "__main__":
    sys.exit(main())
