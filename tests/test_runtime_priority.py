"""The control loop's thread in the real-time class (``imrac.runtime.enter_realtime``): only the
calling thread changes, its children start under the ordinary scheduler, and a system that
does not allow it says so.  ``realtime_when``: a loop that stays ordinary until its flag (the
e-stop) is set, then is real-time until the block ends."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
from typing import Any

import pytest

from imrac.runtime import LOOP_RT_PRIORITY, SharedFlag, enter_realtime, realtime_when

ALLOWED = os.geteuid() == 0  # root (CAP_SYS_NICE alone is not looked for here)
WATCHER = "imrac-realtime-when"


def _policy(tid: int = 0) -> int:
    return os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK


def _in_a_thread(fn: Any) -> Any:
    """Run ``fn`` in a thread of its own (the test's own thread keeps its class) and return
    what it returned, or raise what it raised."""
    out: dict[str, Any] = {}

    def body() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # re-raised in the test's thread
            out["error"] = exc

    t = threading.Thread(target=body)
    t.start()
    t.join(timeout=60)
    if "error" in out:
        raise out["error"]
    return out["value"]


def _enter_and_look() -> tuple[int, int, str]:
    enter_realtime()
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
        capture_output=True, text=True, check=True, timeout=60,
    )  # fmt: skip
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, child.stdout.strip()


@pytest.mark.skipif(not ALLOWED, reason="SCHED_FIFO needs root; the refusal is tested instead")
def test_the_calling_thread_enters_sched_fifo_and_its_children_do_not() -> None:
    policy, priority, child_policy = _in_a_thread(_enter_and_look)
    # The kernel reports the reset-on-fork flag beside the policy.
    assert policy & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
    assert policy & os.SCHED_RESET_ON_FORK
    assert priority == LOOP_RT_PRIORITY
    assert int(child_policy) == os.SCHED_OTHER
    # The test's own thread (another thread of the same process) is untouched.
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_a_system_that_does_not_allow_it_raises_oserror() -> None:
    """Without CAP_SYS_NICE (and RLIMIT_RTPRIO 0): as root, a child with the capability
    dropped (util-linux's setpriv); otherwise this process itself."""
    if not ALLOWED:
        with pytest.raises(OSError):
            _in_a_thread(enter_realtime)
        return
    setpriv = shutil.which("setpriv")
    assert setpriv is not None, "util-linux's setpriv (Debian: essential)"
    code = (
        "import resource; resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
        "from imrac.runtime import enter_realtime\n"
        "try:\n    enter_realtime()\nexcept PermissionError:\n    print('refused')\n"
    )
    out = subprocess.run(
        [setpriv, "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", sys.executable, "-c", code],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 0 and out.stdout.strip() == "refused", (out.stdout, out.stderr)


@pytest.mark.parametrize("bad", [0, 100, -1, 5.0, True, "50", None])
def test_a_priority_outside_1_to_99_is_refused(bad: Any) -> None:
    def refused() -> int:
        with pytest.raises(ValueError, match="1-99"):
            enter_realtime(bad)
        return os.sched_getscheduler(0)  # of the thread that asked: left as it was

    assert _in_a_thread(refused) == os.SCHED_OTHER


def test_imrac_run_realtime_refused_is_one_line_and_exit_2() -> None:
    """``imrac run --realtime`` where SCHED_FIFO is not allowed: one line naming the flag, exit
    2, before the device is opened (nothing on stdout: no run started)."""
    cmd = [sys.executable, "-m", "imrac", "run", "--device", "virtual", "--controller", "pd",
           "--duration", "0.05", "--realtime"]  # fmt: skip
    if ALLOWED:
        setpriv = shutil.which("setpriv")
        assert setpriv is not None, "util-linux's setpriv (Debian: essential)"
        cmd = [setpriv, "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", *cmd]
    prlimit = shutil.which("prlimit")  # RLIMIT_RTPRIO 0: no real-time priority without the cap
    assert prlimit is not None, "util-linux's prlimit (Debian: essential)"
    out = subprocess.run([prlimit, "--rtprio=0", *cmd], capture_output=True, text=True, timeout=300)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "--realtime" in lines[0] and "SCHED_FIFO" in lines[0], lines
    assert out.stdout == ""


def _loop_with_a_watcher() -> dict[str, Any]:
    """A loop thread inside ``realtime_when``: its class before its flag is set, once set and
    after the block; whether the watcher was real-time."""
    flag = SharedFlag()
    seen: dict[str, Any] = {}
    with realtime_when(flag, poll_s=0.001) as on:
        seen["on"] = on
        seen["watchers"] = [t for t in threading.enumerate() if t.name == WATCHER]
        seen["before"] = _policy()
        flag.set()
        # The watcher reads the flag every millisecond: wait for its turn (a count of waits,
        # not a deadline; the test fails below if it never comes).
        for _ in range(10_000):
            if _policy() == os.SCHED_FIFO:
                break
            threading.Event().wait(0.001)
        seen["during"] = _policy()
        seen["priority"] = os.sched_getparam(0).sched_priority
    seen["after"] = _policy()
    seen["left"] = [t for t in threading.enumerate() if t.name == WATCHER]
    return seen


@pytest.mark.skipif(not ALLOWED, reason="SCHED_FIFO needs root; the refusal is tested instead")
def test_realtime_when_raises_the_loop_when_its_flag_is_set_and_restores_it() -> None:
    seen = _in_a_thread(_loop_with_a_watcher)
    assert seen["on"] is True and len(seen["watchers"]) == 1
    assert seen["before"] == os.SCHED_OTHER  # ordinary until the e-stop
    assert seen["during"] == os.SCHED_FIFO and seen["priority"] == LOOP_RT_PRIORITY
    assert seen["after"] == os.SCHED_OTHER  # the block's end gives its class back
    assert seen["left"] == []  # and the watcher is gone


@pytest.mark.skipif(not ALLOWED, reason="SCHED_FIFO needs root; the refusal is tested instead")
def test_realtime_when_leaves_the_loop_ordinary_while_its_flag_is_clear() -> None:
    def look() -> dict[str, Any]:
        flag = SharedFlag()
        with realtime_when(flag, poll_s=0.001) as on:
            watcher = next(t for t in threading.enumerate() if t.name == WATCHER)
            policies = []
            for _ in range(50):  # 50 of the watcher's turns or more
                threading.Event().wait(0.002)
                policies.append(_policy())
            watcher_policy = _policy(watcher.native_id or 0)
        return {"on": on, "policies": set(policies), "watcher": watcher_policy,
                "left": [t for t in threading.enumerate() if t.name == WATCHER]}  # fmt: skip

    seen = _in_a_thread(look)
    assert seen["on"] is True and seen["watcher"] == os.SCHED_FIFO  # the watcher itself is
    assert seen["policies"] == {os.SCHED_OTHER}  # the loop is not
    assert seen["left"] == []


def test_realtime_when_without_the_right_runs_no_watcher() -> None:
    """Where no real-time thread is allowed there is nothing to raise the loop to: the block
    yields False and no watcher thread is left polling."""
    code = (
        "import resource, threading; resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
        "from imrac.runtime import SharedFlag, realtime_when\n"
        "f = SharedFlag(); f.set()\n"
        "with realtime_when(f) as on:\n"
        f"    names = [t.name for t in threading.enumerate() if t.name == {WATCHER!r}]\n"
        "    import os; print(on, names, os.sched_getscheduler(0))\n"
    )
    cmd = [sys.executable, "-c", code]
    if ALLOWED:
        setpriv = shutil.which("setpriv")
        assert setpriv is not None, "util-linux's setpriv (Debian: essential)"
        cmd = [setpriv, "--bounding-set=-sys_nice", "--inh-caps=-sys_nice", *cmd]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "[]", str(os.SCHED_OTHER)], out.stdout


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"priority": 0}, "1-99"), ({"priority": 100}, "1-99"), ({"priority": True}, "1-99"),
     ({"thread_id": 0}, "thread id"), ({"thread_id": -1}, "thread id"),
     ({"thread_id": True}, "thread id"), ({"thread_id": 1.5}, "thread id"),
     ({"poll_s": 0}, "poll_s"), ({"poll_s": -0.001}, "poll_s"), ({"poll_s": 0.5}, "poll_s"),
     ({"poll_s": float("nan")}, "poll_s"), ({"poll_s": "0.001"}, "poll_s")],
)  # fmt: skip
def test_realtime_when_refuses_bad_arguments_before_starting_anything(
    kwargs: dict[str, Any], match: str
) -> None:
    before = threading.active_count()
    with pytest.raises(ValueError, match=match), realtime_when(SharedFlag(), **kwargs):
        pass
    assert threading.active_count() == before


@pytest.mark.skipif(not ALLOWED, reason="SCHED_FIFO needs root; the refusal is tested instead")
def test_realtime_when_gives_back_a_class_the_loop_took_itself() -> None:
    """A real device's loop enters the real-time class itself inside the block; what follows
    the block (the record's close) runs in the class from before it."""

    def look() -> tuple[int, int]:
        with realtime_when(SharedFlag()):
            enter_realtime()
            inside = _policy()
        return inside, _policy()

    assert _in_a_thread(look) == (os.SCHED_FIFO, os.SCHED_OTHER)
