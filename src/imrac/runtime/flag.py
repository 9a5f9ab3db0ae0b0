"""A flag another process sets and the control loop reads every period, without a lock.

``multiprocessing.Event`` guards its flag with a lock shared by every process that uses it:
the loop takes it for each of its stop, e-stop and pause checks (three times a period), and
an e-stop set by the web server waits for it whenever the loop holds it (measured: up to
9 ms beside ``stress-ng --cpu 2``, when the loop was preempted with the lock held).  A
:class:`SharedFlag` is one byte of shared memory: setting it is one store, reading it one
load, and neither can wait for the other process.
"""

from __future__ import annotations

import ctypes
import multiprocessing
from typing import Any, Protocol

__all__ = ["Flag", "SharedFlag"]


class Flag(Protocol):
    """What the loop reads of a stop, e-stop or pause request (``threading.Event`` is one)."""

    def is_set(self) -> bool:
        """True once requested."""
        ...


class SharedFlag:
    """A set/clear flag in shared memory, for processes of one ``multiprocessing`` context.

    Like an event it must reach a child process as one of its arguments when the child is
    started.  It has no ``wait``: the loop polls it once a period.

    Parameters
    ----------
    ctx : multiprocessing context, optional
        The context of the processes that share it (default: ``spawn``).

    Examples
    --------
    >>> f = SharedFlag()
    >>> f.is_set()
    False
    >>> f.set(); f.is_set()
    True
    >>> f.clear(); f.is_set()
    False
    """

    def __init__(self, ctx: Any = None) -> None:
        ctx = ctx or multiprocessing.get_context("spawn")
        self._value: Any = ctx.RawValue(ctypes.c_ubyte, 0)

    def is_set(self) -> bool:
        """True while set."""
        return bool(self._value.value)

    def set(self) -> None:
        """Set it (idempotent)."""
        self._value.value = 1

    def clear(self) -> None:
        """Clear it."""
        self._value.value = 0

    def __repr__(self) -> str:
        return f"SharedFlag({'set' if self.is_set() else 'clear'})"
