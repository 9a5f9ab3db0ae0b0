"""The control loop's thread in the kernel's real-time class (``SCHED_FIFO``).

A loop at 1 kHz must run when its period comes, whatever else the machine does.  Under the
ordinary scheduler (``SCHED_OTHER``) a lower niceness was the other way to ask for that, and
it did harm: ``imrac serve`` and its loop at nice -10, sharing a session (an autogroup) with
``stress-ng --cpu 2`` on a 2-core machine, left the browser on that machine unscheduled for
0.45-6.5 s at a time (docs/performance.md, "The live view's freezes").  A real-time thread
takes the processor only while it runs, and takes nothing from the ordinary scheduler's
shares: the same measurement with the loop's thread at ``SCHED_FIFO`` (two probes) had no
freeze, and the loop kept its periods.  The kernel still keeps 5 % of each second for ordinary tasks
(``kernel.sched_rt_runtime_us``), so a loop that never slept would not lock the machine.
"""

from __future__ import annotations

import os

__all__ = ["LOOP_RT_PRIORITY", "enter_realtime"]

LOOP_RT_PRIORITY = 50
"""``SCHED_FIFO`` priority of a control loop's thread (1-99; the kernel's own interrupt
threads run at 50 too, and nothing else of imrac is real-time)."""


def enter_realtime(priority: int = LOOP_RT_PRIORITY) -> None:
    """Put the calling thread under ``SCHED_FIFO`` at ``priority``.

    Only the calling thread changes; processes it starts later begin under the ordinary
    scheduler again (``SCHED_RESET_ON_FORK``), so a helper never inherits the loop's class.

    Raises
    ------
    OSError
        The system does not allow it (no root or ``CAP_SYS_NICE``), or has no ``SCHED_FIFO``.
    ValueError
        ``priority`` outside 1-99.
    """
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= 99:
        raise ValueError(f"real-time priority must be an integer 1-99, got {priority!r}")
    fifo = getattr(os, "SCHED_FIFO", None)
    if fifo is None:
        raise OSError("this system has no SCHED_FIFO")
    reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
    # pid 0 is the calling thread on Linux (sched_setscheduler acts on a thread id).
    os.sched_setscheduler(0, fifo | reset, os.sched_param(priority))
