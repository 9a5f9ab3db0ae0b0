"""The page's own logic in Debian's Chromium, against a mocked API (Playwright routes: no
server, no session, a few seconds): one cursor for the live samples (each drawn once, whatever
the server repeats), one state, clinical words in degrees, plain words for patients, and the
page under the coming Content-Security-Policy (``'self'`` only: no inline script or style)."""

from __future__ import annotations

import contextlib
import json
import re
import shutil
from collections.abc import Iterator
from importlib import resources
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlparse

import pytest

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
STATIC = Path(str(resources.files("imrac.web") / "static"))
ORIGIN = "http://imrac.test"
CSP = "default-src 'self'; script-src 'self'; style-src 'self'"
TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css"}


def _sample(seq: int, t_s: float, angle: float = 0.2) -> dict[str, Any]:
    return {
        "seq": seq, "t_s": t_s, "desired_rad": [angle, angle, -angle, angle],
        "measured_rad": [angle * 0.9, angle, -angle, angle * 1.1], "voltage_v": [0.5, -0.5, 0, 1],
        "gains": [1.0, 2.0], "faults": 0, "strides": int(t_s // 2.5),
        "time_left_s": 10 - t_s, "paused": False,
    }  # fmt: skip


PATIENT = {
    "id": 1, "name": "Grace Hopper", "record_number": "R-1", "date_of_birth": "1950-03-14",
    "body_mass_kg": 70, "thigh_length_m": 0.45, "shank_length_m": 0.43, "hip_min_deg": -20,
    "hip_max_deg": 100, "knee_min_deg": -5, "knee_max_deg": 120, "notes": "", "archived": False,
}  # fmt: skip


def _live(sid: int | None, state: str, samples: list[dict[str, Any]], **kw: Any) -> dict[str, Any]:
    msg = {"session_id": sid, "patient_id": 1 if sid else None, "state": state, "outcome": None,
           "t_s": samples[-1]["t_s"] if samples else None, "samples": samples, "faults": [],
           "summary": None, "estop": None}  # fmt: skip
    return {**msg, **kw}


@contextlib.contextmanager
def _page(role: str, stream: str | Any | None, poll: Any = None) -> Iterator[Any]:
    """The page at ORIGIN with the API mocked: ``stream`` is the SSE body, or a function of the
    request's query giving it (None: 404, the page polls ``poll(since)`` instead)."""
    from playwright.sync_api import sync_playwright

    assert Path(CHROMIUM).exists(), "Debian's chromium is needed (scripts/test installs it)"
    me = {"username": role, "role": role, "patient_id": 1 if role == "patient" else None,
          "csrf": "token"}  # fmt: skip
    calls: dict[str, int] = {}

    def handle(route: Any) -> None:
        url = urlparse(route.request.url)
        path, q = url.path, parse_qs(url.query)
        calls[path] = calls.get(path, 0) + 1
        if path == "/" or path.startswith("/static/"):
            f = STATIC / ("index.html" if path == "/" else path.removeprefix("/static/"))
            route.fulfill(status=200, body=f.read_bytes(),
                          headers={"Content-Type": TYPES.get(f.suffix, "application/octet-stream"),
                                   "Content-Security-Policy": CSP})  # fmt: skip
        elif path == "/api/sessions/live/stream":
            if stream is None:
                route.fulfill(status=404, json={"detail": "not found"})
            else:
                body = stream(q) if callable(stream) else stream
                route.fulfill(status=200, body=body,
                              headers={"Content-Type": "text/event-stream"})  # fmt: skip
        elif path == "/api/sessions/live" and poll is not None:
            route.fulfill(status=200, json=poll(int(q.get("since", ["0"])[0])))
        else:
            body: Any = {
                "/api/me": me,
                "/api/patients": [PATIENT],
                "/api/sessions": [],
                "/api/devices": [{"name": "virtual", "kind": "virtual", "simulated": True}],
                "/api/patients/1/designs": [],
            }.get(path)
            route.fulfill(status=200 if body is not None else 404,
                          json=body if body is not None else {"detail": "not found"})  # fmt: skip

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True,
                                     args=["--no-sandbox"])  # fmt: skip
        try:
            page = browser.new_page(viewport={"width": 768, "height": 1000})
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.route(f"{ORIGIN}/**", handle)
            page.goto(ORIGIN + "/")
            page.imrac_calls = calls
            yield page
            bad = [e for e in errors if "Failed to load resource" not in e]
            assert not bad, bad  # a CSP violation or a script error
        finally:
            browser.close()


def _stream(*messages: dict[str, Any]) -> str:
    # retry: the mocked stream is one response; the page must not reconnect during the test.
    return "retry: 600000\n\n" + "".join(
        f"id: {m['session_id'] or ''}:{m['samples'][-1]['seq'] if m['samples'] else 0}\n"
        f"data: {json.dumps(m)}\n\n"
        for m in messages
    )


def test_poll_fallback_draws_each_sample_once() -> None:
    """A server without the stream: the page polls one request at a time, and samples the
    server sends again (overlapping polls with the same ``since``, as the old page made, or a
    server ignoring it) are drawn once: the old page drew 56 entries for 2 samples."""
    both = [_sample(1, 0.04), _sample(2, 0.08)]
    with _page("physiotherapist", None, lambda since: _live(7, "running", both)) as page:
        page.wait_for_function("() => window.imracLive && window.imracLive.n >= 2",
                               timeout=15_000)  # fmt: skip
        page.wait_for_timeout(1000)  # ~25 more polls
        assert page.evaluate("window.imracLive.n") == 2
        live = page.evaluate("window.imracLive")
        assert live["mode"] == "poll"
        assert live["seqs"] == [1, 2] and live["n"] == 2, live
        assert live["dups"] > 0 and live["messages"] > 10  # the mock did repeat them
        assert page.locator("#state-label").inner_text() == "Running"


def test_stream_one_cursor_one_state_clinical_words() -> None:
    cause = "left_knee angle 2.1 rad beyond its limit 2.0 rad"
    stream = _stream(
        _live(None, "idle", []),
        _live(5, "starting", []),
        _live(5, "running", [_sample(s, s * 0.04) for s in (1, 2, 3)]),
        _live(5, "running", [_sample(s, s * 0.04) for s in (2, 3, 4)]),  # a resend
        _live(5, "ended", [_sample(5, 0.2)], outcome="fault",
              faults=[{"t_s": 0.2, "cause": cause}],
              summary={"id": 5, "outcome": "fault", "duration_s": 0.2, "strides": 0,
                       "samples": 200, "rms_deg": None, "faults": [{"t_s": 0.2, "cause": cause}]}),
    )  # fmt: skip
    with _page("physiotherapist", stream) as page:
        page.wait_for_function("() => window.imracLive && window.imracLive.state === 'ended'",
                               timeout=15_000)  # fmt: skip
        live = page.evaluate("window.imracLive")
        assert live["mode"] == "stream"
        assert live["seqs"] == [1, 2, 3, 4, 5] and live["dups"] == 2 and live["gaps"] == 0, live
        assert page.locator("#state-label").inner_text() == "Ended: stopped by the safety system"
        banner = page.locator("#fault").inner_text()
        assert "left knee angle 120.3° beyond its limit 114.6°" in banner, banner
        page.locator("#summary").wait_for(state="visible")
        summary = page.locator("#summary").inner_text()
        assert "too short" in summary and "120.3°" in summary, summary
        # Only the server's state is shown: no message about the start beside it.
        assert page.locator("#message").is_hidden()
        text = page.evaluate("document.body.innerText")
        assert not re.search(r"\brad\b", text), text
        sw, iw = page.evaluate("[document.documentElement.scrollWidth, innerWidth]")
        assert sw <= iw


def test_a_stream_that_ends_is_renewed_at_once_from_the_cursor() -> None:
    """A stream's planned end (``renew``): the page opens the next stream itself, resuming
    after its cursor, without waiting for the browser's own reconnection (here ten minutes:
    ``retry: 600000``, so only the page's renewal can fetch the rest)."""
    asked: list[dict[str, list[str]]] = []

    def stream(q: dict[str, list[str]]) -> str:
        asked.append(q)
        if len(asked) == 1:
            return _stream(_live(5, "running", [_sample(s, s * 0.04) for s in (1, 2, 3)])) + (
                'event: renew\ndata: {"after": "5:3"}\n\n'
            )
        return _stream(_live(5, "running", [_sample(s, s * 0.04) for s in (4, 5)]))

    with _page("physiotherapist", stream) as page:
        page.wait_for_function("() => window.imracLive && window.imracLive.seq === 5",
                               timeout=15_000)  # fmt: skip
        live = page.evaluate("window.imracLive")
    assert len(asked) == 2 and asked[1].get("after") == ["5:3"], asked
    assert live["renewals"] == 1 and live["mode"] == "stream", live
    assert live["seqs"] == [1, 2, 3, 4, 5] and live["dups"] == 0 and live["gaps"] == 0, live


def test_new_session_resets_the_plot() -> None:
    stream = _stream(
        _live(5, "running", [_sample(s, s * 0.04) for s in range(1, 40)]),
        _live(6, "running", [_sample(s, s * 0.04) for s in (1, 2)]),
    )
    with _page("physiotherapist", stream) as page:
        page.wait_for_function("() => window.imracLive && window.imracLive.session_id === 6",
                               timeout=15_000)  # fmt: skip
        live = page.evaluate("window.imracLive")
        assert live["seqs"] == [1, 2] and live["n"] == 2 and live["dups"] == 0, live
        assert "session 6" in page.locator("#state-detail").inner_text()


def test_patient_reads_plain_words() -> None:
    cause = "right_hip angle 1.9 rad beyond its limit"
    stream = _stream(
        _live(5, "running", [_sample(1, 0.04)]),
        _live(5, "ended", [_sample(2, 0.08)], outcome="fault",
              faults=[{"t_s": 0.08, "cause": cause}]),
    )  # fmt: skip
    with _page("patient", stream) as page:
        page.wait_for_function("() => window.imracLive && window.imracLive.state === 'ended'",
                               timeout=15_000)  # fmt: skip
        status = page.locator("#patient-status").inner_text()
        assert status == "Stopped safely. Your therapist will check the device.", status
        text = page.evaluate("document.body.innerText")
        assert "beyond" not in text and "right_hip" not in text and "fault" not in text.lower()
        assert page.locator("#estop").inner_text() == "STOP"
        assert page.locator("#physio-view").is_hidden()


@pytest.mark.parametrize("name", ["index.html", "app.js", "app.css"])
def test_no_inline_script_or_style(name: str) -> None:
    """The CSP allows ``'self'`` only: no inline ``<script>``, ``style=``, ``<style>``,
    ``javascript:`` URL or ``on...=`` handler in the markup, no ``setAttribute('style')``."""
    text = (STATIC / name).read_text()
    if name == "index.html":
        assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", text)
        assert not re.search(r"\sstyle\s*=|<style|javascript:|\son[a-z]+\s*=", text, re.I)
        for ref in re.findall(r'(?:src|href)="/static/([^"]+)"', text):
            assert (STATIC / ref).is_file() and "/" not in ref, ref  # served flat from static/
    else:
        assert 'setAttribute("style"' not in text and "innerHTML" not in text
    assert (STATIC / "uPlot.LICENSE").read_text().startswith("The MIT License")
