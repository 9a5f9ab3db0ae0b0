"""The virtual exoskeleton behind a pseudo-terminal: the real serial driver, end to end.

``imrac virtual-device --pty`` opens a pty pair, prints the slave's path and then behaves like
the Arduino at the other end of a USB cable: frames in, STATUS frames out, the firmware's
watchdog, e-stop and fault flags.  By default it runs in lock-step on simulated time: each host
frame advances the leg one period and a TICK frame tells the host the new time (so the host's
loop runs on the device's time, whatever the load); ``lockstep=False`` moves the leg in real
time instead.  Fault injection (corrupted,
dropped and delayed STATUS frames, an encoder glitch, the e-stop input, the device vanishing)
lets the host's handling of each be tested through the same bytes.
"""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .virtual import LockStep, VirtualExoskeleton

__all__ = ["FaultInjection", "PtyDevice", "open_pty"]


@dataclass(frozen=True)
class FaultInjection:
    """Faults the virtual device injects into its own behaviour (all off by default).

    Parameters
    ----------
    corrupt_prob : float
        Probability that a STATUS frame has one byte flipped on the wire.
    drop_prob : float
        Probability that a STATUS frame is lost.
    delay_s : float
        Extra latency of every STATUS frame, s.
    glitch_at_s : float, optional
        From this time on, encoder 0 reads ``glitch_counts`` more (a slipped encoder).
    glitch_counts : int
        Size of the glitch, counts.
    estop_at_s : float, optional
        The MCU's e-stop input opens at this time.
    vanish_at_s : float, optional
        The device disappears (the pty is closed) at this time.
    mute_at_s : float, optional
        From this time on the device stops answering (a hung MCU or a cut wire).
    seed : int
        Seeds the random faults.

    Times count from the first frame the host sends, so a test need not know how long the
    host takes to start; in lock-step they are simulated time.
    """

    corrupt_prob: float = 0.0
    drop_prob: float = 0.0
    delay_s: float = 0.0
    glitch_at_s: float | None = None
    glitch_counts: int = 500
    estop_at_s: float | None = None
    vanish_at_s: float | None = None
    mute_at_s: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("corrupt_prob", "drop_prob"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"{name} must be a probability in [0, 1], got {v!r}")
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ValueError(f"delay_s must be >= 0, got {self.delay_s!r}")
        for name in ("glitch_at_s", "estop_at_s", "vanish_at_s", "mute_at_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a time >= 0, got {v!r}")


def open_pty() -> tuple[int, int, str]:
    """A raw pty pair: (master fd, slave fd, slave path).

    The slave is put in raw mode at once: with the default line discipline the STATUS bytes
    written to the master would be echoed back as if the host had sent them.
    """
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


class PtyDevice:
    """Serve a simulated device on a pty master, in lock-step or in real time.

    Parameters
    ----------
    exo : VirtualExoskeleton or FirmwareInTheLoop
        The device (in real time: a :class:`VirtualExoskeleton` only).
    master_fd : int
        The pty master (non-blocking).
    faults : FaultInjection
    clock : callable
        Monotonic seconds (real time only).
    lockstep : bool
        Simulated time (default): one period per host frame, each followed by a TICK.
    """

    def __init__(
        self,
        exo: LockStep,
        master_fd: int,
        faults: FaultInjection | None = None,
        clock: Callable[[], float] = time.monotonic,
        lockstep: bool = True,
    ) -> None:
        self.exo = exo
        self.fd = master_fd
        self.faults = faults or FaultInjection()
        self.lockstep = bool(lockstep)
        self._buf = bytearray()
        self._clock = clock
        self._rng = np.random.default_rng(self.faults.seed)
        self._queue: deque[tuple[float, bytes]] = deque()
        self.estop_toggle = threading.Event()
        self._glitched = False
        self.frames_in = 0
        self.frames_out = 0

    def _catch_up(self, exo: VirtualExoskeleton, t: float) -> None:
        periods = math.floor((t - exo.t) / exo.dt + 1e-9)
        if periods > 0:
            exo.advance(periods)

    def _apply_timed_faults(self, t: float) -> None:
        f = self.faults
        if f.glitch_at_s is not None and t >= f.glitch_at_s and not self._glitched:
            self._glitched = True
            self.exo.glitch(0, f.glitch_counts)
        if f.estop_at_s is not None and t >= f.estop_at_s:
            self.exo.estop = True
        if self.estop_toggle.is_set():
            self.estop_toggle.clear()
            self.exo.estop = not self.exo.estop

    def _outgoing(self, t: float, data: bytes) -> None:
        f = self.faults
        for frame in data.split(b"\x00")[:-1]:
            raw = bytearray(frame + b"\x00")
            if f.drop_prob and self._rng.random() < f.drop_prob:
                continue
            if f.corrupt_prob and self._rng.random() < f.corrupt_prob:
                i = int(self._rng.integers(0, len(raw) - 1))
                raw[i] ^= 1 << int(self._rng.integers(0, 8))
                if raw[i] == 0:  # keep the framing: corrupt the content, not the delimiter
                    raw[i] = 0x55
            self._queue.append((t + f.delay_s, bytes(raw)))

    def _flush(self, t: float) -> None:
        while self._queue and self._queue[0][0] <= t:
            _, frame = self._queue.popleft()
            if self._write(frame):
                self.frames_out += 1

    def _write(self, frame: bytes) -> bool:
        """Write one frame to the host; False if it was lost."""
        try:
            os.write(self.fd, frame)
        except OSError:
            # Nobody is reading the serial port (or nobody has it open): the bytes are lost,
            # as on a real line.
            return False
        return True

    def _read_host(self, wait_s: float) -> bytes | None:
        """Bytes the host sent, waiting up to ``wait_s``; None if none came."""
        try:
            ready, _, _ = select.select([self.fd], [], [], wait_s)
        except InterruptedError:
            return None
        if not ready:
            return None
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return None
        except OSError:
            # EIO: no process has the slave open (the host closed the port); wait for the
            # next one, as an MCU waits for the next USB connection.
            time.sleep(0.01)
            return None

    def _serve_lockstep(self, stop: threading.Event) -> str:
        f = self.faults
        exo = self.exo
        first: float | None = None  # simulated time of the host's first frame
        while not stop.is_set():
            data = self._read_host(0.05)
            if data is None:
                continue
            self._buf += data
            while (end := self._buf.find(0)) >= 0:
                frame = bytes(self._buf[: end + 1])
                del self._buf[: end + 1]
                if frame == b"\x00":
                    continue
                t = exo.t
                first = t if first is None else first
                ft = t - first
                if f.vanish_at_s is not None and ft >= f.vanish_at_s:
                    return "vanished"
                self._apply_timed_faults(ft)
                out = exo.step_frame(frame)
                self.frames_in += 1
                if f.mute_at_s is None or ft < f.mute_at_s:
                    self._outgoing(t, out)
                self._flush(exo.t)
                # The simulated world's clock is not part of the link under test: never
                # dropped, corrupted or delayed (a muted MCU still lets time pass).
                self._write(exo.tick_frame(exo.last_seq))
        return "stopped"

    def serve(self, stop: threading.Event) -> str:
        """Run until ``stop`` is set (or the fault plan makes the device vanish).

        Returns why it ended: ``"stopped"`` or ``"vanished"``.
        """
        if self.lockstep:
            return self._serve_lockstep(stop)
        if not isinstance(self.exo, VirtualExoskeleton):
            raise TypeError("only the virtual exoskeleton runs in real time")
        exo = self.exo
        t0 = self._clock()
        f = self.faults
        first: float | None = None  # the fault plan's time zero: the host's first frame

        def fault_t(t: float) -> float:
            return -math.inf if first is None else t - first

        while not stop.is_set():
            t = self._clock() - t0
            if f.vanish_at_s is not None and fault_t(t) >= f.vanish_at_s:
                return "vanished"
            self._catch_up(exo, t)
            self._apply_timed_faults(fault_t(t))
            self._flush(t)
            wait = self.exo.dt
            if self._queue:
                wait = min(wait, max(0.0, self._queue[0][0] - t))
            data = self._read_host(wait)
            if data is None:
                continue
            t = self._clock() - t0
            if first is None:
                first = t
            if f.mute_at_s is not None and fault_t(t) >= f.mute_at_s:
                continue
            self._catch_up(exo, t)
            self._apply_timed_faults(fault_t(t))
            exo.write(data)
            out = exo.read()
            self.frames_in += out.count(b"\x00")
            self._outgoing(t, out)
            self._flush(t)
        return "stopped"
