"""A thread in the kernel's real-time class (``SCHED_FIFO``), and a loop that enters it only when
an emergency stop asks.

A loop at 1 kHz must run when its period comes, whatever else the machine does.  Under the
ordinary scheduler (``SCHED_OTHER``) a lower niceness was one way to ask for that, and it did
harm: ``imrac serve`` and its loop at nice -10, sharing a session (an autogroup) with
``stress-ng --cpu 2`` on a 2-core machine, left the browser on that machine unscheduled for
0.45-6.5 s at a time.  The real-time class did harm too, measured later with more sessions
(``benchmarks/bench_live_view.py``): the loop with a simulated exoskeleton costs 47-65 % of a
core, and under ``SCHED_FIFO`` beside the same load the browser went unscheduled for up to
3.2 s (docs/performance.md, "The live view's freezes").  So:

- a loop whose timing is the hardware's (a real device) enters the real-time class where the
  system allows it (:func:`enter_realtime`);
- a loop on a simulated device runs on the device's time, exact whatever the wall clock does,
  and stays under the ordinary scheduler; only its emergency stop must be quick on the wall
  clock, so :func:`realtime_when` keeps a real-time watcher beside it, reading the e-stop flag
  every 2 ms, that puts the loop under ``SCHED_FIFO`` when the flag is set.

The kernel keeps 5 % of each second for ordinary tasks (``kernel.sched_rt_runtime_us``), so a
real-time loop that never slept would not lock the machine.
"""

from __future__ import annotations

import contextlib
import os
import threading
from collections.abc import Iterator

from .flag import Flag

__all__ = ["LOOP_RT_PRIORITY", "enter_realtime", "realtime_when"]

LOOP_RT_PRIORITY = 50
"""``SCHED_FIFO`` priority of a control loop's thread (1-99; the kernel's own interrupt
threads run at 50 too, and nothing else of imrac is real-time)."""


def _check(priority: object, thread_id: object) -> None:
    """The one check of a real-time priority and a thread id (:class:`ValueError`)."""
    if isinstance(thread_id, bool) or not isinstance(thread_id, int) or thread_id < 0:
        raise ValueError(f"thread_id must be a native thread id (0: this one), got {thread_id!r}")
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= 99:
        raise ValueError(f"real-time priority must be an integer 1-99, got {priority!r}")


def enter_realtime(priority: int = LOOP_RT_PRIORITY, *, thread_id: int = 0) -> None:
    """Put a thread under ``SCHED_FIFO`` at ``priority``: the calling thread, or the one whose
    native id (:func:`threading.get_native_id`) is ``thread_id``.

    Only that thread changes; processes and threads it starts later begin under the ordinary
    scheduler again (``SCHED_RESET_ON_FORK``), so a helper never inherits the loop's class.

    Raises
    ------
    OSError
        The system does not allow it (no root or ``CAP_SYS_NICE``), or has no ``SCHED_FIFO``.
    ValueError
        ``priority`` outside 1-99, or ``thread_id`` not a non-negative integer.
    """
    _check(priority, thread_id)
    fifo = getattr(os, "SCHED_FIFO", None)
    if fifo is None:
        raise OSError("this system has no SCHED_FIFO")
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    # pid 0 is the calling thread on Linux (sched_setscheduler acts on a thread id).
    os.sched_setscheduler(thread_id, fifo | reset, os.sched_param(priority))


@contextlib.contextmanager
def realtime_when(
    flag: Flag, thread_id: int | None = None, priority: int = LOOP_RT_PRIORITY,
    poll_s: float = 0.002,
) -> Iterator[bool]:  # fmt: skip
    """While in the block, a real-time watcher puts ``thread_id`` (default: the calling thread)
    under ``SCHED_FIFO`` at ``priority`` within ``poll_s`` of ``flag`` being set; the block's
    end returns it to the class it had at the start, however it changed in the block.

    The watcher reads the flag every ``poll_s`` (an e-stop's :class:`~imrac.runtime.SharedFlag`
    has nothing to wait on) and does nothing else: about 2 % of a core at 2 ms (measured in a
    web session).  Being real-time, it runs at once however busy the machine is.  Where
    the system allows no real-time thread there is nothing to raise the loop to: no watcher
    runs, and the block yields False (True: the watcher is on).

    Raises
    ------
    ValueError
        ``priority`` outside 1-99, ``thread_id`` not a positive integer or ``poll_s`` not in
        (0, 0.1] s.
    """
    target = threading.get_native_id() if thread_id is None else thread_id
    _check(priority, target)
    if target == 0:  # to enter_realtime, 0 is the caller: here that would be the watcher
        raise ValueError("thread_id must be a native thread id, got 0")
    if not (isinstance(poll_s, (int, float)) and 0 < poll_s <= 0.1):
        raise ValueError(f"poll_s must be in (0, 0.1] s, got {poll_s!r}")
    done = threading.Event()
    ready = threading.Event()
    realtime = [False]
    before = (os.sched_getscheduler(target), os.sched_getparam(target))

    def watch() -> None:
        try:
            enter_realtime(priority)
            realtime[0] = True
        except OSError:
            return  # not allowed here: nor would raising the loop be
        finally:
            ready.set()
        while not done.wait(poll_s):
            if flag.is_set():
                with contextlib.suppress(OSError):  # the loop's thread has ended
                    enter_realtime(priority, thread_id=target)
                return

    watcher = threading.Thread(target=watch, name="imrac-realtime-when", daemon=True)
    watcher.start()
    ready.wait()
    try:
        yield realtime[0]
    finally:
        done.set()
        watcher.join()
        # Back to the class it had, raised here or by the caller inside the block: what
        # follows (a record's close) is no loop's work.
        with contextlib.suppress(OSError):
            if (os.sched_getscheduler(target), os.sched_getparam(target)) != before:
                os.sched_setscheduler(target, *before)
