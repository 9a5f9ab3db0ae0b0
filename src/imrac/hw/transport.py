"""Byte transports to the exoskeleton's microcontroller: serial (pyserial), TCP, in-process.

A transport moves bytes and nothing else; framing, integrity and meaning are
:mod:`imrac.hw.protocol`'s and :class:`imrac.hw.Device`'s.  Every transport raises
:class:`LinkError` when the other end is gone (cable pulled, pty closed, TCP reset), so the
runtime can tell "no data yet" (``b""``) from "no link".
"""

from __future__ import annotations

import math
import select
import socket
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from ..errors import DeviceError
from .virtual import VirtualExoskeleton

__all__ = [
    "DEFAULT_BAUD",
    "LinkError",
    "SerialTransport",
    "TcpTransport",
    "Transport",
    "VirtualTransport",
    "port_in_use",
]

DEFAULT_BAUD = 1_000_000
"""Serial rate the firmware uses by default (``docs/protocol.md``: ~2.5 kHz pipelined)."""


class LinkError(DeviceError, OSError):
    """The link to the device is gone (or could not be opened)."""


@runtime_checkable
class Transport(Protocol):
    """What :class:`~imrac.hw.Device` needs from a link."""

    description: str

    def write(self, data: bytes) -> None:
        """Send bytes (raises :class:`LinkError` if the link is gone)."""
        ...

    def read(self, timeout_s: float = 0.0) -> bytes:
        """Bytes received so far, waiting up to ``timeout_s`` for the first; ``b""`` if none."""
        ...

    def close(self) -> None:
        """Release the link (idempotent)."""
        ...


def port_in_use(port: str) -> int | None:
    """The process holding ``port``'s exclusive lock (an imrac run has it open), or None.

    Read from ``/proc/locks`` without opening the port: opening a serial port raises DTR,
    which resets an Arduino, and the run holding it would lose its device.  Elsewhere than
    Linux, None (the exclusive open still refuses a second user).
    """
    import os

    try:
        st = os.stat(port)
        with open("/proc/locks", encoding="ascii", errors="replace") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    dev = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    for line in lines:
        # "1: FLOCK  ADVISORY  WRITE 4242 00:19:7 0 EOF" (a blocked waiter has "->")
        parts = line.split()
        if "->" in parts or len(parts) < 6 or parts[1] != "FLOCK" or parts[5] != dev:
            continue
        try:
            return int(parts[4])
        except ValueError:
            return None
    return None


class SerialTransport:
    """A serial port through pyserial (USB-serial to the Arduino, or a pseudo-terminal).

    Parameters
    ----------
    port : str
        Device path, e.g. ``/dev/ttyACM0`` or the pty printed by ``imrac virtual-device``.
    baud : int
        Line rate (ignored by a pty).
    """

    def __init__(self, port: str, baud: int = DEFAULT_BAUD) -> None:
        import serial  # pyserial: imported here so the numerics never pull it in

        self._serial_exc: type[Exception] = serial.SerialException
        holder = port_in_use(port)
        if holder is not None:
            raise LinkError(f"serial port {port} is in use by process {holder} (another run?)")
        try:
            self._port = serial.Serial(port, baud, timeout=0, write_timeout=0.1, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkError(f"cannot open serial port {port}: {exc}") from None
        self.description = f"serial:{port}@{baud}"

    def write(self, data: bytes) -> None:
        try:
            self._port.write(data)
        except (self._serial_exc, OSError) as exc:
            raise LinkError(f"{self.description}: write failed: {exc}") from None

    def read(self, timeout_s: float = 0.0) -> bytes:
        try:
            waiting = self._port.in_waiting
            if not waiting and timeout_s > 0:
                ready, _, _ = select.select([self._port.fileno()], [], [], timeout_s)
                if not ready:
                    return b""
                waiting = max(1, self._port.in_waiting)
            if not waiting:
                return b""
            data = bytes(self._port.read(waiting))
        except (self._serial_exc, OSError) as exc:
            raise LinkError(f"{self.description}: read failed: {exc}") from None
        if not data and timeout_s > 0:
            # select said readable but nothing came: the other end has hung up.
            raise LinkError(f"{self.description}: the device disconnected")
        return data

    def fileno(self) -> int:
        """File descriptor, for ``select`` in the relay."""
        return int(self._port.fileno())

    def close(self) -> None:
        try:
            self._port.close()
        except (self._serial_exc, OSError):
            pass


class TcpTransport:
    """A TCP stream (the Raspberry Pi relay, ``imrac relay``).

    Parameters
    ----------
    host, port : str, int
        Where the relay listens.
    connect_timeout_s : float
        Longest wait for the connection.
    """

    def __init__(self, host: str, port: int, connect_timeout_s: float = 3.0) -> None:
        self.description = f"tcp://{host}:{port}"
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as exc:
            raise LinkError(f"cannot connect to {self.description}: {exc}") from None
        # Nagle would hold a 17-byte command for up to 40 ms: far beyond one control period.
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock.setblocking(False)

    @classmethod
    def from_socket(cls, sock: socket.socket, description: str) -> TcpTransport:
        """Wrap an accepted socket (the relay's side)."""
        self = cls.__new__(cls)
        self.description = description
        self._sock = sock
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.setblocking(False)
        return self

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        deadline = time.monotonic() + 0.1
        while view:
            try:
                n = self._sock.send(view)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise LinkError(f"{self.description}: send buffer full") from None
                select.select([], [self._sock], [], 0.01)
                continue
            except OSError as exc:
                raise LinkError(f"{self.description}: send failed: {exc}") from None
            view = view[n:]

    def read(self, timeout_s: float = 0.0) -> bytes:
        if timeout_s > 0:
            ready, _, _ = select.select([self._sock], [], [], timeout_s)
            if not ready:
                return b""
        try:
            data = self._sock.recv(65536)
        except BlockingIOError:
            return b""
        except OSError as exc:
            raise LinkError(f"{self.description}: receive failed: {exc}") from None
        if not data:
            raise LinkError(f"{self.description}: the peer closed the connection")
        return data

    def fileno(self) -> int:
        """File descriptor, for ``select`` in the relay."""
        return self._sock.fileno()

    def close(self) -> None:
        try:
            self._sock.close()
        except OSError:
            pass


class VirtualTransport:
    """The virtual exoskeleton in this process: in lock-step, or following a clock.

    Without ``clock`` (the default) it runs in lock-step
    (:meth:`~imrac.hw.virtual.VirtualExoskeleton.lockstep`): every host frame advances it one
    period and a TICK reports the new time, so the host's loop runs on simulated time.  With a
    ``clock`` the simulation is first advanced to ``clock()`` (whole periods) on every call, so
    it moves in real time (``time.monotonic``) or with a test's fake clock.

    Parameters
    ----------
    exo : VirtualExoskeleton, optional
        Default: the 2023 joint models, 1 ms steps, the firmware's defaults.
    clock : callable, optional
        Seconds, monotonic: the exoskeleton's time follows it (no TICKs).
    """

    def __init__(
        self,
        exo: VirtualExoskeleton | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.exo = exo if exo is not None else VirtualExoskeleton()
        self._clock = clock
        self._t0 = clock() if clock is not None else 0.0
        self._closed = False
        self._out = bytearray()
        self.description = "virtual"

    def _catch_up(self) -> None:
        if self._closed:
            raise LinkError("virtual: the device is closed")
        if self._clock is None:
            return
        target = self._clock() - self._t0
        periods = math.floor((target - self.exo.t) / self.exo.dt + 1e-9)
        if periods > 0:
            self.exo.advance(periods)

    def write(self, data: bytes) -> None:
        self._catch_up()
        if self._clock is None:
            self._out += self.exo.lockstep(data)
        else:
            self.exo.write(data)

    def read(self, timeout_s: float = 0.0) -> bytes:
        self._catch_up()
        if self._clock is None:
            data = bytes(self._out)
            self._out.clear()
            return data
        return self.exo.read()

    def close(self) -> None:
        self._closed = True
