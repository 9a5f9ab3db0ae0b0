"""The e-stop's path, press to zero duty, beside ``stress-ng --cpu 2`` (issue #16).

Run: ``.venv/bin/python benchmarks/bench_estop.py`` (``--src DIR``, repeatable, to time other
source trees side by side; ``--baseline REV`` to add the ``src`` of a git revision, exported
with ``git archive``; ``--presses N`` per tree and condition; ``--json``)

Each tree is served as a user runs it (``python -m imrac serve`` on the virtual exoskeleton,
SQLite), one Debian Chromium page per tree (Playwright).  Each press: start a 30 s session,
wait until it has run a while, press the e-stop, and read from the page and the server

- *sent*: press to the browser sending the request (Resource Timing ``requestStart``);
- *server*: press to the server taking it (its ``requested_epoch``);
- *zero duty*: press to the loop's first zero command (``acted_epoch``);
- *loop*: the server taking it to that command (the session's own part: its flag, and for a
  loop on a simulated device the watcher that raises it to real time).

The press is the page's own figure (``estopClickEpoch``: since 1bcfccd the input event's time,
before it the handler's, a few ms later).  Two conditions: the session alone, and with a
design computing for the patient on the same server (``--no-design`` leaves it out): every
press of the first, then every press of the second (a design outlasts its press, and designs
pile up).  The trees are interleaved (one press each per round), so a change in the
machine's load reaches every column alike.  Medians and maxima in ms, and each tree's median
zero-duty time as a ratio to the first tree's.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
PASSWORD = "bench-password-1"
SENT = (
    "(() => { const t = window.imracLive.estopClickEpoch * 1000 - performance.timeOrigin;"
    " const e = performance.getEntriesByType('resource').find(r =>"
    " r.name.endsWith('/api/sessions/live/estop') && r.fetchStart >= t);"
    " return (performance.timeOrigin + e.requestStart) / 1000; })()"
)
DESIGN = (
    "fetch('/api/patients/1/designs', {method: 'POST', credentials: 'same-origin',"
    " headers: {'X-CSRF-Token': csrf, 'Content-Type': 'application/json'},"
    " body: JSON.stringify({method: 'pso', seed: %d})}).then(r => r.status)"
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def _served(src: Path, work: Path, *, with_pid: bool = False) -> Iterator[Any]:
    """``imrac serve`` of ``src`` on a fresh SQLite file in ``work``: its URL (and its pid)."""
    env = {**os.environ, "PYTHONPATH": str(src), "OPENBLAS_NUM_THREADS": "1"}
    db = work / "bench.db"
    subprocess.run([sys.executable, "-m", "imrac", "user", "add", "physio", "--role",
                    "physiotherapist", "--db", str(db)], input=PASSWORD + "\n", text=True,
                   check=True, env=env, capture_output=True)  # fmt: skip
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "imrac", "serve", "--port", str(port), "--db",
                          str(db)], env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
                break
            except OSError:
                if p.poll() is not None or time.monotonic() > deadline:
                    raise SystemExit(f"imrac serve ({src}) did not start") from None
                time.sleep(0.1)
        url = f"http://127.0.0.1:{port}"
        yield (url, p.pid) if with_pid else url
    finally:
        p.terminate()
        p.wait(30)


def _page(browser: Any, url: str, width: int = 1280, init: str | None = None) -> Any:
    """A page logged in as the physiotherapist with one patient (``init``: a script run before
    the page's own)."""
    page = browser.new_page(viewport={"width": width, "height": 1000})
    if init is not None:
        page.add_init_script(init)
    page.goto(url)
    page.fill("input[name=username]", "physio")
    page.fill("input[name=password]", PASSWORD)
    page.click("#login-form button[type=submit]")
    page.wait_for_selector("#estop", state="visible")
    if page.locator("#new-patient").get_attribute("open") is None:
        page.click("#new-patient summary")
    for name, value in (("name", "Grace Hopper"), ("record_number", "R-1"),
                        ("date_of_birth", "1950-03-14")):  # fmt: skip
        page.fill(f"#patient-form input[name={name}]", value)
    page.click("#patient-form button[type=submit]")
    page.locator("#patients li", has_text="Grace Hopper").first.wait_for()
    return page


def _press(page: Any, design: bool, seed: int) -> dict[str, float]:
    page.fill("#session-form input[name=duration_s]", "30")
    page.click("#start")
    page.wait_for_function("() => window.imracLive.state === 'running' && "
                           "window.imracLive.n > 5", timeout=120_000)  # fmt: skip
    if design:
        assert page.evaluate(DESIGN % seed) == 202
        page.wait_for_timeout(4000)  # the design under way (its process started)
    page.wait_for_timeout(1500)
    # Resource Timing keeps 250 entries: a page that ran many sessions has filled it, and the
    # press's request would not be listed.
    page.evaluate("performance.clearResourceTimings()")
    page.click("#estop")
    page.wait_for_function("() => window.imracLive.estop && window.imracLive.estop.acted_epoch"
                           " && window.imracLive.estopResponse", timeout=30_000)  # fmt: skip
    live = page.evaluate("window.imracLive")
    pressed = float(live["estopClickEpoch"])
    out = {
        "sent": float(page.evaluate(SENT)) - pressed,
        "server": float(live["estopResponse"]["requested_epoch"]) - pressed,
        "zero duty": float(live["estop"]["acted_epoch"]) - pressed,
        # The session's own part: the server's request to the loop's first zero command.
        "loop": float(live["estop"]["acted_epoch"])
        - float(live["estopResponse"]["requested_epoch"]),
    }
    page.wait_for_function("() => window.imracLive.state === 'ended'", timeout=120_000)
    page.wait_for_timeout(500)
    return out


def _export(rev: str, into: Path) -> Path:
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True,
                         capture_output=True).stdout  # fmt: skip
    into.mkdir(parents=True, exist_ok=True)
    path = into / "baseline.tar"
    path.write_bytes(tar)
    with tarfile.open(path) as t:
        t.extractall(into, filter="data")
    return into / "src"


def _trees(src: list[str], baseline: str | None, tmp: Path) -> tuple[list[Path], list[str]]:
    """The source trees to compare (``baseline``'s exported first; none given: this checkout's)
    and their labels."""
    trees = [Path(s).resolve() for s in src]
    if baseline:
        trees.insert(0, _export(baseline, tmp / "baseline"))
    if not trees:
        trees = [ROOT / "src"]
    labels = [baseline if baseline and i == 0 else str(t) for i, t in enumerate(trees)]
    return trees, labels


def _browser_under_load(stack: contextlib.ExitStack, stress: str, seconds: int) -> Any:
    """``stress-ng --cpu 2`` for at most ``seconds`` and a headless Debian Chromium, both ended
    with ``stack``."""
    from playwright.sync_api import sync_playwright

    load = subprocess.Popen([stress, "--cpu", "2", "--timeout", str(seconds), "--quiet"])
    stack.callback(load.wait, 30)
    stack.callback(load.terminate)
    pw = stack.enter_context(sync_playwright())
    browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
    stack.callback(browser.close)
    return browser


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--src", action="append", default=[])
    ap.add_argument("--baseline", help="git revision whose src is timed first")
    ap.add_argument("--presses", type=int, default=6)
    ap.add_argument("--no-design", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    stress = shutil.which("stress-ng")
    if stress is None:
        raise SystemExit("needs stress-ng (scripts/test installs it)")

    conditions = ["alone"] if args.no_design else ["alone", "design beside"]
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        trees, labels = _trees(args.src, args.baseline, Path(tmp))
        urls = []
        for i, t in enumerate(trees):
            work = Path(tmp) / f"tree{i}"
            work.mkdir()
            urls.append(stack.enter_context(_served(t, work)))
        browser = _browser_under_load(stack, stress, 3600)
        pages = [_page(browser, u) for u in urls]
        got: dict[tuple[int, str], list[dict[str, float]]] = {}
        # The condition outermost: a design outlasts the press it was started for, and the
        # next session's would not be "alone".
        for c in conditions:
            for r in range(args.presses):
                for i, page in enumerate(pages):
                    one = _press(page, c != "alone", r)
                    got.setdefault((i, c), []).append(one)
                    print(f"round {r + 1}/{args.presses} {labels[i]} {c}: "
                          f"{one['zero duty'] * 1e3:.1f} ms", file=sys.stderr)  # fmt: skip
    rows = []
    for (i, c), presses in got.items():
        row: dict[str, Any] = {"tree": labels[i], "condition": c, "presses": len(presses)}
        for leg in ("sent", "server", "zero duty", "loop"):
            xs = [p[leg] * 1e3 for p in presses]
            row[f"{leg} median ms"] = round(statistics.median(xs), 1)
            row[f"{leg} max ms"] = round(max(xs), 1)
        first = statistics.median(p["zero duty"] for p in got[(0, c)])
        row["zero duty ratio"] = round(statistics.median(p["zero duty"] for p in presses)
                                       / first, 2)  # fmt: skip
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    cols = list(rows[0])
    print(" | ".join(cols))
    for row in rows:
        print(" | ".join(str(row[k]) for k in cols))
    return 0


if __name__ == "__main__":
    sys.exit(main())
