"""End to end in a real headless Chromium (Debian's, driven by Playwright; no browser download),
beside ``stress-ng --cpu 2`` (both cores busy) on the virtual exoskeleton's simulated time:

- the clinic at 1280 px and on a 768 px tablet (no sideways scrolling): log in, keyboard reach
  of the e-stop and Start, create patients, archive one (confirmed, undone), run a session,
  the live plots (time axis, both legs, desired and range-of-motion limits, text alternatives,
  degrees only), pause, emergency stop while paused (click to zero duty within a control period
  + 50 ms), the session summary and the history, and the patient's own plain-language view;
- the emergency stop while the session is still starting: nothing ever moves;
- the live view over 60 s: >= 20 updates/s, no duplicate and no missing sample, then the
  emergency stop while running, timed.

Screenshots of each state go to ``test-artifacts/``."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import re
import shutil
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .conftest import require, thread_policies

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parent.parent
ARTIFACTS = ROOT / "test-artifacts"
# The server runs this checkout's package (a worktree beside an editable install included).
ENV = {
    **os.environ, "OPENBLAS_NUM_THREADS": "1",
    "PYTHONPATH": os.environ.get("PYTHONPATH") or str(ROOT / "src"),
}  # fmt: skip
# Clicking Start until the page says "running" is the session's start-up: the settings go to
# the standby process the server started with itself, which opens the device and the record
# (docs/web.md, "Start-up"; measured on a 2-core machine: 1.4-1.7 s quiet, 2.3-7.6 s beside
# `stress-ng --cpu 2`, the higher figures when the first session catches the standby still
# warming up).  Playwright's default 5 s is below the loaded figures; 30 s leaves ~4x margin.
STARTUP_TIMEOUT_MS = 30_000
# Waits on the session's progress: the virtual device's simulated time runs behind the wall
# clock on a loaded machine (measured 0.55-0.8x beside `stress-ng --cpu 2`, 0.15-0.25x with
# other test suites beside too, load average 13): 4 simulated seconds took 27 s of wall time.
PROGRESS_TIMEOUT_MS = 90_000
PASSWORD = "e2e-password-1"
CONTROL_PERIOD_S = 1e-3  # imrac serve's loop at 1 kHz
ESTOP_BUDGET_S = CONTROL_PERIOD_S + 0.050  # issue #16: one control period + 50 ms
# When the browser sent the press's e-stop request (the first after the press: a press while
# starting is sent again once the start returns), epoch s, from Resource Timing.
ESTOP_SENT = (
    "(() => { const t = window.imracLive.estopClickEpoch * 1000 - performance.timeOrigin;"
    " const e = performance.getEntriesByType('resource').find(r =>"
    " r.name.endsWith('/api/sessions/live/estop') && r.fetchStart >= t);"
    " return (performance.timeOrigin + e.requestStart) / 1000; })()"
)
# What the 60 s measurement reads from the page: [now ms, updates, messages, seq, t_s].
MARK = "(l => [performance.now(), l.updates, l.messages, l.seq, l.t_s])(window.imracLive)"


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


def _python_niceness_below(pid: int) -> dict[int, int]:
    """The niceness of every Python process below ``pid``: the server, its session process and
    writer (not Chromium, which sets its own threads' priorities)."""
    out = {}
    for c in _descendants(pid):
        try:
            exe = Path(f"/proc/{c}/cmdline").read_bytes().split(b"\0")[0]
            if b"python" in exe:
                out[c] = os.getpriority(os.PRIO_PROCESS, c)
        except (OSError, ProcessLookupError):
            continue
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _add_user(db: Path, name: str, role: str, patient_id: int | None = None) -> None:
    extra = [] if patient_id is None else ["--patient-id", str(patient_id)]
    subprocess.run(
        [sys.executable, "-m", "imrac", "user", "add", name, "--role", role, "--db", str(db),
         *extra], input=PASSWORD + "\n", text=True, check=True, env=ENV,
    )  # fmt: skip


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
    _add_user(db, "physio", "physiotherapist")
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


@pytest.fixture
def both_cores_busy() -> Iterator[None]:
    """``stress-ng --cpu 2`` beside the test (issue #16's measurement conditions)."""
    stress = shutil.which("stress-ng")
    require(stress is not None, "stress-ng", "the measurements under load run beside "
            "`stress-ng --cpu 2` (scripts/test installs it)")  # fmt: skip
    assert stress is not None
    p = subprocess.Popen([stress, "--cpu", "2", "--timeout", "900", "--quiet"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    time.sleep(0.5)
    assert p.poll() is None, "stress-ng did not start"
    yield
    below = _descendants(p.pid)
    p.terminate()
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(timeout=10)
    for c in below:  # its workers, should any outlive the parent's SIGTERM handling
        with contextlib.suppress(ProcessLookupError):
            os.kill(c, 9)


@contextlib.contextmanager
def _browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "Debian's chromium is needed (scripts/test installs it)"
    ARTIFACTS.mkdir(exist_ok=True)
    # Chromium as shipped (headless, its emulated GPU).  The live view's freezes of 0.45-6.5 s
    # beside `stress-ng --cpu 2` were not the GPU's: they came from `imrac serve` taking nice
    # -10 (docs/performance.md, "The live view's freezes"); turning the GPU off (an earlier
    # attempt here) did not remove them.
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            yield browser
        finally:
            browser.close()


def _page(browser: Any, width: int) -> Any:
    page = browser.new_page(viewport={"width": width, "height": 1000})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.imrac_errors = errors  # checked by _no_page_errors
    return page


def _no_page_errors(page: Any) -> None:
    # A refused resource (CSP) or a script error shows here; a 4xx/5xx answer the page handles
    # (e.g. no session yet) is logged by Chromium as "Failed to load resource".
    bad = [e for e in page.imrac_errors if "Failed to load resource" not in e]
    assert not bad, bad


def _shot(page: Any, name: str, full_page: bool = True) -> None:
    # The page redraws only the plots on screen (they come up to date as they scroll into
    # view); a full-page screenshot shows them all, so all are drawn first.
    if full_page:
        page.evaluate("window.imracDrawAll && window.imracDrawAll()")
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=full_page)
    # The drawing and raster the shot caused (every plot, the whole page) are the test's work,
    # not the page's: let the renderer finish them (two frames) before the next press, whose
    # time is measured.
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


def _no_sideways_scroll(page: Any) -> None:
    sw, iw = page.evaluate("[document.documentElement.scrollWidth, window.innerWidth]")
    assert sw <= iw, f"the page scrolls sideways: {sw} px wide in a {iw} px window"


def _no_rad(page: Any) -> None:
    text = page.evaluate("document.body.innerText")
    assert not re.search(r"\brad\b", text), "the page shows 'rad': degrees everywhere"


def _login(page: Any, url: str, user: str) -> None:
    from playwright.sync_api import expect

    page.goto(url)
    page.fill("input[name=username]", user)
    page.fill("input[name=password]", PASSWORD)
    page.click("#login-form button[type=submit]")
    expect(page.locator("#estop")).to_be_visible()


def _create_patient(page: Any, name: str, record: str, notes: str = "") -> None:
    from playwright.sync_api import expect

    details = page.locator("#new-patient")
    if details.get_attribute("open") is None:
        page.click("#new-patient summary")
    page.fill("#patient-form input[name=name]", name)
    page.fill("#patient-form input[name=record_number]", record)
    page.fill("#patient-form input[name=date_of_birth]", "1950-03-14")
    page.fill("#patient-form textarea[name=notes]", notes)
    page.click("#patient-form button[type=submit]")
    expect(page.locator("#patients li", has_text=name)).to_have_count(1)


def _state(page: Any) -> str:
    return str(page.evaluate("window.imracLive.state"))


def _wait_state(page: Any, state: str, timeout_ms: int = PROGRESS_TIMEOUT_MS) -> None:
    page.wait_for_function(f"() => window.imracLive && window.imracLive.state === '{state}'",
                           timeout=timeout_ms)  # fmt: skip


def _start(page: Any, duration_s: float) -> dict[str, Any]:
    """Click Start; Start is disabled until the server has answered. The server's answer."""
    from playwright.sync_api import expect

    page.fill("#session-form input[name=duration_s]", str(duration_s))
    with page.expect_response(
        lambda r: r.url.endswith("/api/sessions") and r.request.method == "POST",
        timeout=STARTUP_TIMEOUT_MS,
    ) as started:
        page.click("#start")
        expect(page.locator("#start")).to_be_disabled()
        expect(page.locator("#session-state")).to_have_attribute("data-state", "starting")
    answer = started.value.json()
    assert started.value.status == 201, answer
    return dict(answer)


def _estop_latency(page: Any) -> tuple[float, float, float]:
    """Press the e-stop; seconds from the press (the input event's time) to the loop commanding
    zero duty, and of that to the browser sending the request and to the server taking it
    (a failed budget then says where the time went)."""
    page.click("#estop")
    page.wait_for_function(
        "() => window.imracLive.estop && window.imracLive.estop.acted_epoch && window.imracLive"
        ".estopResponse",
        timeout=15_000,
    )
    live = page.evaluate("window.imracLive")
    assert live["estopClickEpoch"], live
    pressed = float(live["estopClickEpoch"])
    acted = float(live["estop"]["acted_epoch"])
    sent = float(page.evaluate(ESTOP_SENT))
    server = float(live["estopResponse"]["requested_epoch"])
    return acted - pressed, sent - pressed, server - pressed


def _latency_text(what: str, latency: tuple[float, float, float]) -> str:
    return (f"e-stop ({what}): {latency[0] * 1e3:.1f} ms press to zero duty: "
            f"{latency[1] * 1e3:.1f} ms press to request sent, "
            f"{latency[2] * 1e3:.1f} ms press to server")  # fmt: skip


def _record(db: Path, session_id: int) -> tuple[list[tuple[Any, ...]], list[tuple[Any, ...]]]:
    con = sqlite3.connect(db)
    events = con.execute(
        "SELECT t_s, kind, cause FROM events WHERE session_id = ? ORDER BY id", (session_id,)
    ).fetchall()
    rows = con.execute(
        "SELECT t_s, voltage_left_hip_v, voltage_left_knee_v, voltage_right_hip_v, "
        "voltage_right_knee_v FROM samples WHERE session_id = ? ORDER BY k",
        (session_id,),
    ).fetchall()
    con.close()
    return events, rows


@pytest.mark.parametrize("width", [1280, 768])
def test_clinic(server: tuple[str, Path], both_cores_busy: None, width: int) -> None:
    from playwright.sync_api import expect

    url, db = server
    tag = f"{width}px"
    with _browser() as browser:
        page = _page(browser, width)
        page.goto(url)
        _no_sideways_scroll(page)
        _shot(page, f"{tag}-1-login")
        _login(page, url, "physio")
        expect(page.locator("#physio-view")).to_be_visible()
        _create_patient(page, "Grace Hopper", "R-1001", notes="CONFIDENTIAL-NOTE knee surgery")
        _create_patient(page, "Ada Lovelace", "R-1002")
        expect(page.locator("#patients li", has_text="R-1001")).to_contain_text("1950-03-14")

        # Archiving is confirmed, and can be undone.
        ada = page.locator("#patients li", has_text="Ada Lovelace")
        ada.locator("button.archive").click()
        expect(page.locator("#confirm")).to_be_visible()
        expect(page.locator("#confirm-text")).to_contain_text("Ada Lovelace")
        page.locator("#estop").click(trial=True, timeout=2000)  # not behind a modal
        _shot(page, f"{tag}-2-archive-confirm")
        page.click("#confirm-cancel")
        expect(ada).to_have_count(1)
        ada.locator("button.archive").click()
        page.click("#confirm-ok")
        expect(page.locator("#patients li", has_text="Ada Lovelace")).to_have_count(0)
        expect(page.locator("#undo")).to_be_visible()
        _shot(page, f"{tag}-3-archived-undo")
        page.click("#undo-button")
        expect(page.locator("#patients li", has_text="Ada Lovelace")).to_have_count(1)
        page.locator("#patients li", has_text="Grace Hopper").locator("button.pick").click()
        expect(page.locator("#selected-patient")).to_contain_text("Grace Hopper")
        _no_sideways_scroll(page)
        _shot(page, f"{tag}-4-patients")

        # Keyboard: the e-stop and Start are reachable by Tab, with a visible focus ring.
        page.evaluate("document.activeElement && document.activeElement.blur()")
        page.mouse.click(1, 999)
        reached: dict[str, str] = {}
        for _ in range(80):
            page.keyboard.press("Tab")
            el = page.evaluate(
                "(() => { const e = document.activeElement, s = getComputedStyle(e);"
                " return [e.id, s.outlineStyle, s.outlineWidth]; })()"
            )
            if el[0] in ("estop", "start") and el[0] not in reached:
                assert el[1] != "none" and el[2] not in ("0px", ""), f"no visible focus: {el}"
                reached[el[0]] = el[2]
            if len(reached) == 2:
                break
        assert set(reached) == {"estop", "start"}, f"reached by Tab: {reached}"

        # A session: Start is disabled while starting; one state shown, from the server.
        answer = _start(page, 40)
        _shot(page, f"{tag}-5-starting")
        assert answer["standby"] in ("ready", "warming"), answer
        _wait_state(page, "running", STARTUP_TIMEOUT_MS)
        expect(page.locator("#start")).to_be_disabled()
        # More than one stride: the summary has tracking figures.
        page.wait_for_function("() => window.imracLive.t_s > 4", timeout=PROGRESS_TIMEOUT_MS)
        expect(page.locator("#state-label")).to_have_text("Running")
        expect(page.locator("#state-detail")).to_contain_text("Grace Hopper")
        expect(page.locator("#fault")).to_be_hidden()
        expect(page.locator("#message")).to_be_hidden()
        # The plots: a time axis, both legs told apart, desired and the limits drawn, and a
        # text alternative with the current values in degrees.
        for plot in ("hip", "knee"):
            legend = page.locator(f"#plot-{plot} .u-legend")
            for label in ("left measured", "left desired", "right measured", "right desired",
                          "range-of-motion limit"):  # fmt: skip
                expect(legend).to_contain_text(label)
            expect(page.locator(f"#cap-{plot}")).to_contain_text("°")
            expect(page.locator(f"#cap-{plot}")).to_contain_text("range of motion")
            label = page.locator(f"#plot-{plot}").get_attribute("aria-label") or ""
            assert re.search(r"left -?\d+\.\d°.*right -?\d+\.\d°", label), label
        expect(page.locator("#plot-hip .u-axis").first).to_be_attached()
        # The page's samples: each once, in order, none missing (the old page's overlapping
        # polls drew 56 entries for 2 samples).
        live = page.evaluate("window.imracLive")
        assert live["dups"] == 0 and live["gaps"] == 0, live
        assert live["seqs"] == list(range(live["seqs"][0], live["seqs"][0] + len(live["seqs"])))
        t_last = page.evaluate("window.imracLive.t_s")
        assert t_last < 40, t_last  # the plot's time is the session's, not a sample count
        _no_rad(page)
        _no_sideways_scroll(page)
        _shot(page, f"{tag}-6-running")

        page.click("#pause")
        _wait_state(page, "paused")
        expect(page.locator("#state-label")).to_have_text("Paused")
        expect(page.locator("#resume")).to_be_enabled()
        _shot(page, f"{tag}-7-paused")

        latency = _estop_latency(page)
        _wait_state(page, "ended")
        assert page.evaluate("window.imracLive.outcome") == "estop"
        expect(page.locator("#state-label")).to_have_text("Ended: emergency stop")
        expect(page.locator("#fault")).to_contain_text("Emergency stop")
        expect(page.locator("#start")).to_be_enabled()
        # The summary: duration, strides, RMS per joint, faults.
        summary = page.locator("#summary")
        expect(summary).to_be_visible(timeout=10_000)
        for word in ("Duration", "Strides", "RMS error, left hip", "RMS error, right knee",
                     "Faults"):  # fmt: skip
            expect(summary).to_contain_text(word)
        expect(page.locator("#history tbody tr")).to_have_count(1, timeout=10_000)
        expect(page.locator("#history tbody tr").first).to_contain_text("emergency stop")
        _no_rad(page)
        _no_sideways_scroll(page)
        _shot(page, f"{tag}-8-ended-summary")
        _no_page_errors(page)
        session_id = int(page.evaluate("window.imracLive.session_id"))
        grace = page.evaluate(
            "fetch('/api/patients').then(r => r.json())"
            ".then(ps => ps.find(p => p.name === 'Grace Hopper').id)"
        )

        # The patient's own view: plain words, no fault text, no clinical notes.
        _add_user(db, "grace", "patient", grace)
        ppage = _page(browser, width)
        _login(ppage, url, "grace")
        expect(ppage.locator("#patient-view")).to_be_visible()
        expect(ppage.locator("#patient-status")).to_contain_text("Stopped safely")
        expect(ppage.locator("#my-history tbody tr")).to_have_count(1, timeout=10_000)
        text = ppage.evaluate("document.body.innerText")
        assert "CONFIDENTIAL-NOTE" not in text
        assert "stop request" not in text and "fault" not in text.lower(), text  # raw causes
        expect(ppage.locator("#estop")).to_be_visible()
        _no_rad(ppage)
        _no_sideways_scroll(ppage)
        _shot(ppage, f"{tag}-9-patient")
        _no_page_errors(ppage)
    assert latency[0] <= ESTOP_BUDGET_S, _latency_text("paused", latency)
    # The motors: from the period the e-stop was seen, every recorded voltage is zero.
    events, rows = _record(db, session_id)
    t_fault = next(t for t, kind, cause in events if kind == "fault" and "emergency" in cause)
    after = [r for r in rows if r[0] >= t_fault - 1e-9]
    assert after and all(v == 0.0 for r in after for v in r[1:])
    assert any(v != 0.0 for r in rows if r[0] < t_fault for v in r[1:])
    assert max(r[0] for r in rows) - t_fault < 2e-3  # the run ended in that period


def test_estop_while_starting(server: tuple[str, Path], both_cores_busy: None) -> None:
    """The e-stop is live while the session starts: a session the server still saw starting
    ends at its first period, having commanded nothing but zero; one that was already moving
    when the press reached it stops within the budget, as when running."""
    from playwright.sync_api import expect

    url, db = server
    with _browser() as browser:
        page = _page(browser, 768)
        _login(page, url, "physio")
        _create_patient(page, "Grace Hopper", "R-1001")
        page.fill("#session-form input[name=duration_s]", "10")
        page.click("#start")
        expect(page.locator("#start")).to_be_disabled()
        expect(page.locator("#session-state")).to_have_attribute("data-state", "starting")
        # The screen a clinician sees (the state bar, Start disabled, the e-stop), not the
        # whole page: the plots have no data yet, and drawing them all is work the press
        # would queue behind.
        _shot(page, "starting-1-before-estop", full_page=False)
        page.click("#estop")
        # What the page showed when the press went out: a session starting, not idle.  Its
        # display, not `imracLive.state`: the server's own "starting" reaches an idle page's
        # stream up to 0.2 s later (and later under load), a race the press need not win.
        was = page.evaluate("document.getElementById('session-state').dataset.state")
        _wait_state(page, "ended", STARTUP_TIMEOUT_MS + PROGRESS_TIMEOUT_MS)
        assert page.evaluate("window.imracLive.outcome") == "estop"
        expect(page.locator("#state-label")).to_have_text("Ended: emergency stop")
        expect(page.locator("#fault")).to_contain_text("Emergency stop")
        _no_rad(page)
        _no_sideways_scroll(page)
        _shot(page, "starting-2-estopped")
        session_id = int(page.evaluate("window.imracLive.session_id"))
        # What the server found the session in when the e-stop reached it: with the standby's
        # start-up 0.1-0.5 s the press can land once the session runs, so both branches are
        # judged below (tests/test_web_sessions.py holds a start in `starting` and catches
        # that state every time).
        page.wait_for_function("() => window.imracLive.estopResponse", timeout=15_000)
        live = page.evaluate("window.imracLive")
        server_saw = live["estop"] and live["estop"]["state"]
        sent = float(page.evaluate(ESTOP_SENT))
        _no_page_errors(page)
    assert was in ("starting", "running", "stopping", "ended"), was
    assert server_saw in ("starting", "running"), server_saw
    events, rows = _record(db, session_id)
    estop = [t for t, kind, cause in events if kind == "fault" and "emergency" in cause]
    assert len(estop) == 1, events
    # Zero from the e-stop's period on, and the run ended in that period.
    assert all(v == 0.0 for r in rows if r[0] >= estop[0] - 1e-9 for v in r[1:])
    assert max(r[0] for r in rows) - estop[0] < 2e-3
    moved = any(v != 0.0 for r in rows for v in r[1:])
    pressed = float(live["estopClickEpoch"])
    latency = (float(live["estop"]["acted_epoch"]) - pressed, sent - pressed,
               float(live["estopResponse"]["requested_epoch"]) - pressed)  # fmt: skip
    (ARTIFACTS / "estop-while-starting.json").write_text(json.dumps({
        "server_saw": server_saw, "moved": moved, "estop_t_s": estop[0],
        "press_to_zero_duty_s": latency[0], "press_to_request_sent_s": latency[1],
        "press_to_server_s": latency[2],
    }))  # fmt: skip
    if server_saw == "starting":
        # Before its first period: nothing but zero was ever commanded, the e-stop at t = 0.
        assert not moved, "e-stopped while starting, it moved"
        assert estop == [0.0], events
    elif moved:
        # It was moving when the e-stop came: the running case's budget.
        assert latency[0] <= ESTOP_BUDGET_S, _latency_text("starting, then running", latency)
    # else: running on the server but nothing had moved yet (the e-stop came before the
    # loop's first non-zero command): the duty was zero from before the press to the end.


def test_live_view_60s_under_load(server: tuple[str, Path], both_cores_busy: None) -> None:
    """>= 20 updates/s over 60 s, every sample once and none missing; then the e-stop while
    running, click to zero duty within a control period + 50 ms."""
    url, db = server
    with _browser() as browser:
        page = _page(browser, 768)
        _login(page, url, "physio")
        _create_patient(page, "Grace Hopper", "R-1001")
        _start(page, 80)
        _wait_state(page, "running", STARTUP_TIMEOUT_MS)
        page.wait_for_function("() => window.imracLive.n > 5", timeout=PROGRESS_TIMEOUT_MS)
        # The server and the session's processes keep the niceness they were started with,
        # and the loop on this simulated device is not real-time: at nice -10, and later
        # real-time, it starved this browser for seconds (docs/performance.md, "The live
        # view's freezes").  As root one thread is: the e-stop's watcher, which raises the
        # loop when the e-stop comes.
        ours = os.getpriority(os.PRIO_PROCESS, 0)
        niceness = _python_niceness_below(os.getpid())
        assert len(niceness) >= 3 and set(niceness.values()) == {ours}, niceness
        policies = {(p, tid): pol for p in niceness for tid, pol in thread_policies(p).items()}
        fifo = [k for k, pol in policies.items() if pol & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO]
        assert len(fifo) == (1 if os.geteuid() == 0 else 0), fifo
        # The loop runs on its process's main thread: ordinary, as every other thread.
        assert all(tid != p for p, tid in fifo), fifo
        marks = []
        for _ in range(7):  # 0, 10, ..., 60 s
            marks.append(page.evaluate(MARK))
            if len(marks) < 7:
                page.wait_for_timeout(10_000)
        assert _state(page) == "running"
        _shot(page, "live-60s")
        latency = _estop_latency(page)
        _wait_state(page, "ended")
        live = page.evaluate(
            "(({seqs, dups, gaps, received, session_id, renewals, mode}) => ({seqs, dups, gaps,"
            " received, session_id, renewals, mode}))(window.imracLive)"
        )
        _no_page_errors(page)
    # Per 10 s of wall time: the page's updates, the stream's messages, the samples and the
    # session's simulated seconds (what the figures depend on when an update is missed).
    per_s = [
        [round((b[i] - a[i]) / ((b[0] - a[0]) / 1000.0), 2) for i in range(1, 5)]
        for a, b in itertools.pairwise(marks)
    ]
    figures = {"updates, messages, samples, simulated s per s": per_s, "estop_s": latency,
               "load average 1, 5, 15 min": os.getloadavg()}  # fmt: skip
    (ARTIFACTS / "live-60s.json").write_text(json.dumps(figures))
    assert min(r[0] for r in per_s) >= 20.0, figures
    seqs = live["seqs"]
    assert live["dups"] == 0 and live["received"] == len(seqs), live["dups"]
    assert seqs == list(range(1, len(seqs) + 1)), "missing or repeated samples"
    assert len(seqs) >= 60 * 20
    # The 20 s streams were renewed by the page (no reconnection delay), every sample once.
    assert live["mode"] == "stream" and live["renewals"] >= 3, live["renewals"]
    assert latency[0] <= ESTOP_BUDGET_S, _latency_text("running", latency)
    events, rows = _record(db, int(live["session_id"]))
    t_fault = next(t for t, kind, cause in events if kind == "fault" and "emergency" in cause)
    assert all(v == 0.0 for r in rows if r[0] >= t_fault - 1e-9 for v in r[1:])
