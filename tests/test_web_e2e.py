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

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def server(tmp_path: Path) -> Iterator[tuple[str, Path]]:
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
    p.terminate()
    p.wait(timeout=10)
    if p.stderr is not None:
        p.stderr.close()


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
        page.click("#start")
        expect(page.locator("#message")).to_contain_text("running")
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
