"""The loop's clocks: wall time for a real exoskeleton, the device's own time for a simulated one.

A real device lives in wall time: the loop waits for each deadline on the monotonic clock and
the safety layer rightly faults when the link goes quiet.  A simulated device (the in-process
virtual exoskeleton, the pty virtual device, the emulated microcontroller) runs in lock-step:
each host frame advances it exactly one period and a TICK frame reports its new time.  On a
:class:`DeviceClock` the loop waits for that TICK instead of a wall deadline, so a descheduled
host cannot let the plant run on: the same loop, safety layer and controllers, on simulated
time, bit-reproducible for a seed whatever the machine's load.
"""

from __future__ import annotations

import math
import time
from typing import Protocol

from ..errors import InputError
from ..hw.device import Device, Measurement
from ..hw.transport import LinkError

__all__ = [
    "CLOCK_MODES",
    "Clock",
    "ClockError",
    "DeviceClock",
    "LoopClock",
    "check_clock_mode",
    "check_pace",
    "device_clock_serves",
    "probe_device_clock",
]

CLOCK_MODES = ("auto", "wall", "device")
"""``--clock`` values: ``auto`` takes the device's time when it sends TICKs, else wall time."""


class ClockError(InputError):
    """A clock that cannot serve this device (e.g. ``device`` time for a real device)."""


def check_clock_mode(mode: str) -> str:
    """``mode`` if it is one of :data:`CLOCK_MODES`, else :class:`ClockError`."""
    if mode not in CLOCK_MODES:
        raise ClockError(f"clock must be one of {', '.join(CLOCK_MODES)}, got {mode!r}")
    return mode


def check_pace(pace: float | None) -> float | None:
    """``pace`` if None or a positive finite factor, else :class:`ClockError`."""
    if pace is not None and not (math.isfinite(pace) and pace > 0):
        raise ClockError(f"pace must be a positive factor, got {pace!r}")
    return pace


class LoopClock(Protocol):
    """What :func:`~imrac.runtime.run_realtime` needs from a clock."""

    def now(self) -> float:
        """Seconds on this clock."""
        ...

    def sleep_until(self, deadline: float) -> None:
        """Return at (or just after) ``deadline`` on this clock."""
        ...


class Clock:
    """Monotonic wall time and a precise wait: sleep to within ``spin_s`` of the deadline,
    then spin.

    ``time.sleep`` alone overshoots by 50-100 µs on a loaded Linux box; the spin removes that
    at the cost of a fraction of a core.
    """

    def __init__(self, spin_s: float = 3e-4) -> None:
        self.spin_s = float(spin_s)

    def now(self) -> float:
        """Seconds, monotonic."""
        return time.perf_counter()

    def sleep_until(self, deadline: float) -> None:
        """Return at (or just after) ``deadline``."""
        remaining = deadline - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < deadline:
            pass


class DeviceClock:
    """The simulated device's time, as its TICK frames report it.

    Parameters
    ----------
    device : Device
        A device that sends TICKs (:attr:`~imrac.hw.Device.simulated`).
    pace : float, optional
        At most this many simulated seconds per wall second (1.0: never faster than real
        time, for a live display).  Under load the run falls behind real time; it never
        faults for it.  None (default): as fast as the device goes.
    stall_s : float
        Wall seconds without the device's time advancing before the link counts as lost
        (:class:`~imrac.hw.LinkError`): a simulated device that hangs is a dead link, however
        long the host may be descheduled.

    Examples
    --------
    >>> from imrac.hw.device import open_device
    >>> dev = open_device("virtual")
    >>> _ = dev.heartbeat(); _ = dev.receive()
    >>> clock = DeviceClock(dev)
    >>> clock.now()
    0.001
    >>> _ = dev.send_zero(); clock.sleep_until(0.002); clock.now()
    0.002
    """

    def __init__(self, device: Device, *, pace: float | None = None, stall_s: float = 10.0):
        check_pace(pace)
        if not (math.isfinite(stall_s) and stall_s > 0):
            raise ClockError(f"stall_s must be positive, got {stall_s!r}")
        self.device = device
        self.pace = pace
        self.stall_s = float(stall_s)
        # Pacing a simulated device only keeps its time level with the wall for a live display;
        # the control runs on the device's time, exact whatever the wall does.  So the wait
        # sleeps without the spin (which cost a third of a core at 1 kHz and starved the
        # browser beside it); a late wake-up is made up on the next period's deadline.
        self._wall = Clock(spin_s=0.0)
        self._origin: tuple[float, float] | None = None  # (simulated, wall) of the first wait

    def now(self) -> float:
        """The device's simulated time, s."""
        return self.device.sim_time_s

    def sync(self) -> None:
        """Wait until the device has ended the period of every frame sent so far (its TICK
        acknowledging the last one is in): lock-step.

        Raises
        ------
        LinkError
            The device's time did not advance for :attr:`stall_s` wall seconds.
        """
        started = time.monotonic()
        while not self.device.caught_up:
            if not self.device.pump(timeout_s=0.05):
                waited = time.monotonic() - started
                if waited > self.stall_s:
                    raise LinkError(
                        f"{self.device.description}: the simulated device's time stopped at "
                        f"{self.device.sim_time_s:.3f} s (no TICK for {waited:.0f} s)"
                    )

    def sleep_until(self, deadline: float) -> None:
        """Wait for the TICK that ends the last frame's period (then, if paced, for the wall
        clock to reach ``deadline``).

        In lock-step the device's time reaches the next deadline exactly when the period of
        the frame sent in this one ends: the wait is for that, not for a time value.
        """
        self.sync()
        if self.pace is not None:
            if self._origin is None:
                self._origin = (deadline, self._wall.now())
            sim0, wall0 = self._origin
            self._wall.sleep_until(wall0 + (deadline - sim0) / self.pace)


def device_clock_serves(device: Device, mode: str, rate_hz: float) -> bool:
    """Whether the loop runs on ``device``'s time under clock ``mode``, once it has answered.

    Raises
    ------
    ClockError
        ``mode`` is ``device`` and the device sends no TICK, or a simulated device's period is
        not the loop's (the safe state is sent first).
    """
    check_clock_mode(mode)
    period_us = 1e6 / rate_hz
    if device.simulated and mode != "wall":
        if device.sim_period_us != round(period_us):
            device.send_zero()
            raise ClockError(
                f"{device.description} is simulated with a {device.sim_period_us} µs period; "
                f"the loop runs at {rate_hz:g} Hz ({period_us:g} µs): start the device at the "
                "loop's rate"
            )
        return True
    if mode == "device":
        device.send_zero()
        raise ClockError(
            f"--clock device needs a simulated device; {device.description} sends no TICK "
            "(a real device runs on wall time: --clock wall)"
        )
    return False


def probe_device_clock(device: Device, mode: str, rate_hz: float, timeout_s: float = 2.0) -> None:
    """Ask a just-opened device, motors off (heartbeats only), whether ``mode`` can run on it,
    before anything is recorded: front ends call it so that a refused clock is bad input
    (exit 2) with no session record.  A device that does not answer is left to the loop (it
    reports ``no_device``).

    Raises
    ------
    ClockError
        As :func:`device_clock_serves`.
    LinkError
        The link failed.
    """
    check_clock_mode(mode)
    if mode == "wall":
        return
    started = time.monotonic()
    got: list[Measurement] = []
    while not got and time.monotonic() - started < timeout_s:
        device.heartbeat()
        got = device.receive(timeout_s=0.02)
    if not got:
        return
    if not device.simulated:
        device.heartbeat()
        device.receive(timeout_s=0.1)  # a TICK read apart from its STATUS
    device_clock_serves(device, mode, rate_hz)
