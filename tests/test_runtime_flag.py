"""The lock-free flag the web server stops a session's loop with: set in one process, seen in
the other, both ways, and never a lock the other process could hold."""

from __future__ import annotations

import multiprocessing
from typing import Any

from imrac.runtime import Flag, SharedFlag


def _child(request: Any, answer: Any) -> None:
    # Wait for the parent's request (polled, as the loop polls), then answer.
    while not request.is_set():
        pass
    request.clear()
    answer.set()


def test_a_flag_set_in_one_process_is_seen_in_the_other() -> None:
    ctx = multiprocessing.get_context("spawn")
    request, answer = SharedFlag(ctx), SharedFlag(ctx)
    p = ctx.Process(target=_child, args=(request, answer))
    p.start()
    try:
        assert not answer.is_set()
        request.set()
        p.join(120)  # the child exits once it has seen the request and answered
        assert p.exitcode == 0
        assert answer.is_set() and not request.is_set()  # its clear() reached us too
    finally:
        if p.is_alive():
            p.kill()
            p.join()


def test_a_flag_has_no_lock() -> None:
    # What makes it safe for the e-stop: multiprocessing.Event's flag sits behind a lock
    # shared with the loop's process; this one is one byte, with nothing to wait for.
    f = SharedFlag()
    assert not hasattr(f._value, "get_lock")
    f.set()
    f.set()  # idempotent
    assert f.is_set() and repr(f) == "SharedFlag(set)"


def test_an_event_and_a_shared_flag_are_both_flags() -> None:
    import threading

    def seen(flag: Flag) -> bool:
        return flag.is_set()

    e = threading.Event()
    e.set()
    assert seen(e) and not seen(SharedFlag())
