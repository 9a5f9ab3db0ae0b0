"""End to end in a real headless Chromium (Debian's, driven by Playwright; no browser download):
log in, create a patient, run a virtual session, watch the plot update, press the emergency
stop, check the motors were at zero within a control period, find the session in the history."""

from __future__ import annotations

import os
import shutil
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
# Clicking Start until the page says "running" is the session's start-up: the settings go to
# the standby process the server started with itself, which opens the device and the record
# (docs/web.md, "Start-up"; measured on a 2-core machine: 1.4-1.7 s quiet, 2.3-7.6 s beside
# `stress-ng --cpu 2`, the higher figures when the first session catches the standby still
# warming up).  Playwright's default 5 s is below the loaded figures; 30 s leaves ~4x margin.
STARTUP_TIMEOUT_MS = 30_000


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    out: set[int] = set()
    todo = [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.add(c)
            todo.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def server(tmp_path: Path) -> Iterator[tuple[str, Path]]:
    # numba's on-disk cache first: on a fresh checkout compiling the loop's kernels is a one-time
    # cost (tens of seconds on a loaded machine) that a full run pays in the earlier tests; here
    # it would be charged to whichever session comes first, whatever the order of the tests.
    subprocess.run(
        [sys.executable, "-c", "import queue\nfrom imrac.web._live import _warm_up\n"
         "_warm_up(queue.Queue(), strict=True)"], check=True, env=ENV, timeout=600,
    )  # fmt: skip
    db = tmp_path / "e2e.db"
    subprocess.run(
        [sys.executable, "-m", "imrac", "user", "add", "physio", "--role", "physiotherapist",
         "--db", str(db)], input="e2e-password-1\n", text=True, check=True, env=ENV,
    )  # fmt: skip
    port = _free_port()
    p = subprocess.Popen(
        [sys.executable, "-m", "imrac", "serve", "--port", str(port), "--db", str(db)],
        env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            break
        except OSError:
            if p.poll() is not None:
                err = p.stderr.read() if p.stderr else ""
                raise AssertionError(f"imrac serve exited: {err}") from None
            time.sleep(0.1)
    else:
        p.kill()
        raise AssertionError("imrac serve did not start")
    yield f"http://127.0.0.1:{port}", db
    below = _descendants(p.pid)  # the standby session process (and multiprocessing's helper)
    p.terminate()
    p.wait(timeout=10)
    if p.stderr is not None:
        p.stderr.close()
    # Nothing the server started outlives it.
    deadline = time.monotonic() + 10
    while (left := {c for c in below if _alive(c)}) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, f"processes left behind by imrac serve: {sorted(left)}"


def test_browser_session_with_emergency_stop(server: tuple[str, Path]) -> None:
    from playwright.sync_api import expect, sync_playwright

    url, db = server
    assert Path(CHROMIUM).exists(), "Debian's chromium is needed (.ci/run installs it)"
    ARTIFACTS.mkdir(exist_ok=True)
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox"])  # fmt: skip
        page = browser.new_page(viewport={"width": 1200, "height": 1400})
        page.goto(url)
        page.fill("input[name=username]", "physio")
        page.fill("input[name=password]", "e2e-password-1")
        page.click("#login-form button[type=submit]")
        expect(page.locator("#physio-view")).to_be_visible()
        page.click("#new-patient summary")
        page.fill("#patient-form input[name=name]", "Grace")
        page.click("#patient-form button[type=submit]")
        expect(page.locator("#patients li").first).to_contain_text("Grace")
        page.screenshot(path=str(ARTIFACTS / "1-patient.png"))
        page.fill("#session-form input[name=duration_s]", "10")
        with page.expect_response(
            lambda r: r.url.endswith("/api/sessions") and r.request.method == "POST",
            timeout=STARTUP_TIMEOUT_MS,
        ) as started:
            page.click("#start")
        expect(page.locator("#message")).to_contain_text("running", timeout=STARTUP_TIMEOUT_MS)
        # It ran in the process the server had prepared, not in one spawned on the click.
        assert started.value.json()["standby"] in ("ready", "warming"), started.value.json()
        # The plot updates: the live feed keeps arriving.
        page.wait_for_function("window.imracLive && window.imracLive.n > 10", timeout=15000)
        n1 = page.evaluate("window.imracLive.n")
        page.wait_for_timeout(600)
        n2 = page.evaluate("window.imracLive.n")
        assert n2 > n1
        page.screenshot(path=str(ARTIFACTS / "2-live.png"))
        page.click("#estop")
        expect(page.locator("#fault")).to_contain_text("EMERGENCY STOP")
        page.wait_for_function("window.imracLive && window.imracLive.running === false",
                               timeout=15000)  # fmt: skip
        expect(page.locator("#fault")).to_contain_text("emergency stop")
        page.screenshot(path=str(ARTIFACTS / "3-estop.png"))
        expect(page.locator("#history tbody tr")).to_have_count(1, timeout=10000)
        expect(page.locator("#history tbody tr").first).to_contain_text("fault")
        page.screenshot(path=str(ARTIFACTS / "4-history.png"))
        browser.close()
    # The motors: from the period the e-stop was seen, every recorded voltage is zero.
    con = sqlite3.connect(db)
    t_fault = con.execute(
        "SELECT t_s FROM events WHERE kind = 'fault' AND cause LIKE 'emergency stop%'"
    ).fetchone()[0]
    rows = con.execute(
        "SELECT t_s, voltage_left_hip_v, voltage_left_knee_v, voltage_right_hip_v, "
        "voltage_right_knee_v FROM samples ORDER BY k"
    ).fetchall()
    con.close()
    after = [r for r in rows if r[0] >= t_fault - 1e-9]
    assert after and all(v == 0.0 for r in after for v in r[1:])
    assert any(v != 0.0 for r in rows if r[0] < t_fault for v in r[1:])
    assert max(r[0] for r in rows) - t_fault < 2e-3  # the run ended in that period
