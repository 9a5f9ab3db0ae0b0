"""One ``Device`` interface over any transport: voltages out, measured angles in.

``open_device("virtual")``, ``open_device("serial:/dev/ttyACM0@1000000")`` and
``open_device("tcp://192.168.4.1:5000")`` return the same :class:`Device`; only the bytes'
route differs.  The device converts between SI units and the wire (volts to duty +
direction, encoder counts to rad), numbers the frames, and keeps the round-trip latency of
every acknowledged command.  It never decides whether a voltage is safe: that is the
runtime's safety layer, which every command passes before it gets here.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..defaults import SUPPLY_V
from ..errors import InputError
from ..plants import voltage_to_pwm
from .protocol import (
    NUM_MOTORS,
    Command,
    ErrorKind,
    FrameReader,
    Heartbeat,
    Message,
    Packet,
    ProtocolError,
    Status,
    Tick,
    encode,
)
from .transport import (
    DEFAULT_BAUD,
    SerialTransport,
    TcpTransport,
    Transport,
    VirtualTransport,
)
from .virtual import VirtualExoskeleton

if TYPE_CHECKING:
    from ..plants import JointModel

FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_KEPT_ERRORS",
    "Device",
    "DeviceSpecError",
    "Measurement",
    "open_device",
    "parse_device_spec",
    "parse_host_port",
]


MAX_KEPT_ERRORS = 1000
"""How many undecodable frames a :class:`Device` keeps (it counts them all)."""


class DeviceSpecError(InputError):
    """A ``--device`` string that names no device."""


@dataclass(frozen=True)
class Measurement:
    """One STATUS turned into SI units.

    Attributes
    ----------
    angles_rad : ndarray (4,)
        Joint angles LH, LK, RH, RK, rad (encoder counts × 2π / counts per revolution).
    status : Status
        The frame as received (MCU time, faults, applied duty and direction).
    received_s : float
        Host monotonic time at which it was read, s.
    rtt_s : float or None
        Round trip of the host frame it acknowledges (None if that frame is unknown).
    """

    angles_rad: FloatArray
    status: Status
    received_s: float
    rtt_s: float | None


class Device:
    """The exoskeleton's MCU behind a byte transport.

    Parameters
    ----------
    transport : Transport
        Serial, TCP or in-process virtual link.
    counts_per_rev : int
        Encoder counts per joint revolution after quadrature decoding.
    v_max : float
        Supply voltage a full duty delivers, V.
    clock : callable
        Monotonic seconds, for the round-trip times.

    Examples
    --------
    >>> dev = open_device("virtual")
    >>> seq = dev.send_voltage([1.0, -2.0, 0.0, 0.0])
    >>> m = dev.receive()[-1]
    >>> m.status.ack_seq == seq, m.status.duty, m.status.direction
    (True, (21, 42, 0, 0), (0, 1, 0, 0))
    >>> dev.close()
    """

    def __init__(
        self,
        transport: Transport,
        counts_per_rev: int = 8192,
        v_max: float = SUPPLY_V,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if counts_per_rev <= 0:
            raise ValueError(f"counts_per_rev must be positive, got {counts_per_rev!r}")
        if not (math.isfinite(v_max) and v_max > 0):
            raise ValueError(f"v_max must be a positive voltage, got {v_max!r}")
        self.transport = transport
        self.counts_per_rev = int(counts_per_rev)
        self.v_max = float(v_max)
        self._clock = clock
        self._reader = FrameReader()
        self._seq = 0
        self._sent: OrderedDict[int, float] = OrderedDict()
        self.errors: deque[ProtocolError] = deque(maxlen=MAX_KEPT_ERRORS)
        """The latest frames from the MCU that failed to decode (bad CRC, bad COBS, ...), in
        order; at most :data:`MAX_KEPT_ERRORS` (a noisy line must not grow a long session's
        memory): :attr:`error_count` counts them all."""
        self.error_count = 0
        """Every frame that failed to decode since the device was opened."""
        self.last_command: Command | None = None
        self.sim_time_us: int | None = None
        """The simulated device's time from its latest TICK, µs (None: no TICK yet; a real
        device never sends one)."""
        self.sim_period_us: int | None = None
        """Simulated time one host frame advances, µs (from the TICKs)."""
        self._pending: list[Measurement] = []
        self._caught_up = True  # nothing sent, nothing to wait for

    @property
    def description(self) -> str:
        """The transport, e.g. ``serial:/dev/pts/3@1000000``."""
        return self.transport.description

    def send(self, message: Message) -> int:
        """Frame and send one message; returns its sequence number."""
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        frame = encode(message, seq)
        self._caught_up = False
        self._sent[seq] = self._clock()
        while len(self._sent) > 256:  # only recent frames can still be acknowledged
            self._sent.popitem(last=False)
        self.transport.write(frame)
        if isinstance(message, Command):
            self.last_command = message
        return seq

    def send_voltage(self, voltage_v: ArrayLike, enable: bool = True) -> int:
        """Command the four motors (V, LH LK RH RK): duty and direction as the MCU takes them.

        ``enable=False`` (or all-zero voltage) is the safe state.
        """
        v = np.asarray(voltage_v, dtype=float).reshape(NUM_MOTORS)
        if not np.all(np.isfinite(v)):
            raise ValueError("refusing to send a non-finite voltage")
        duty, direction = voltage_to_pwm(v, self.v_max)
        d = tuple(int(x) for x in duty)
        r = tuple(int(x) for x in direction)
        return self.send(Command(d, r, bool(enable)))  # type: ignore[arg-type]

    def send_zero(self) -> int:
        """Zero duty, drivers disabled: the safe state."""
        return self.send(Command((0, 0, 0, 0), (0, 0, 0, 0), False))

    def heartbeat(self) -> int:
        """Keep-alive / status poll (does not refresh the MCU's motor watchdog)."""
        return self.send(Heartbeat())

    @property
    def last_seq(self) -> int:
        """``seq`` of the last frame sent (meaningless before the first)."""
        return (self._seq - 1) & 0xFFFF

    @property
    def caught_up(self) -> bool:
        """A simulated device has ended the period of every frame sent (a TICK acknowledging
        the last frame has arrived since it was sent): all its replies so far are in.  A TICK
        for another sender's frame (a relay's safe-state command) does not undo it."""
        return self._caught_up

    @property
    def simulated(self) -> bool:
        """True once the device has sent a TICK: it runs on simulated time."""
        return self.sim_time_us is not None

    @property
    def sim_time_s(self) -> float:
        """The simulated device's time, s (``-inf`` before its first TICK)."""
        return -math.inf if self.sim_time_us is None else self.sim_time_us * 1e-6

    def pump(self, timeout_s: float = 0.0) -> bool:
        """Read what has arrived (waiting up to ``timeout_s`` for the first bytes) and keep it
        for :meth:`receive`; TICK frames update :attr:`sim_time_us` at once.  Returns whether
        any bytes came."""
        data = self.transport.read(timeout_s)
        if not data:
            return False
        now = self._clock()
        q = 2.0 * math.pi / self.counts_per_rev
        for item in self._reader.feed(data):
            if isinstance(item, ProtocolError):
                self.errors.append(item)
                self.error_count += 1
                continue
            msg = item.message
            if isinstance(msg, Tick):
                self.sim_time_us, self.sim_period_us = msg.t_us, msg.period_us
                if msg.ack_seq == self.last_seq:
                    self._caught_up = True
                continue
            if not isinstance(msg, Status):
                self.errors.append(_unexpected(item))
                self.error_count += 1
                continue
            sent = self._sent.pop(msg.ack_seq, None)
            self._pending.append(
                Measurement(
                    angles_rad=np.asarray(msg.counts, dtype=float) * q,
                    status=msg,
                    received_s=now,
                    rtt_s=None if sent is None else now - sent,
                )
            )
        return True

    def receive(self, timeout_s: float = 0.0) -> list[Measurement]:
        """STATUS frames received since the last call, as measurements (oldest first).

        Waits up to ``timeout_s`` for the first bytes (not if some are already kept by
        :meth:`pump`).  Frames that fail to decode are kept in :attr:`errors`; a frame of the
        wrong direction counts as an error too.
        """
        self.pump(0.0 if self._pending else timeout_s)
        out, self._pending = self._pending, []
        return out

    def close(self) -> None:
        """Close the transport (send :meth:`send_zero` first if the motors may be on)."""
        self.transport.close()


def _unexpected(packet: Packet) -> ProtocolError:
    return ProtocolError(
        ErrorKind.TYPE, f"host received a {type(packet.message).__name__}, not a STATUS"
    )


def parse_host_port(text: str, *, lowest_port: int = 1, form: str = "HOST:PORT") -> tuple[str, int]:
    """``HOST:PORT`` (IPv6 hosts in brackets) as ``(host, port)``; ValueError saying what is
    wrong (``form``: how the expected syntax is named).  ``lowest_port=0`` admits port 0
    (listen on any free port)."""
    host, colon, port_s = text.rpartition(":")
    if not colon or not host:
        raise ValueError(f"expected {form}, got {text!r}")
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"port {port_s!r} is not an integer") from None
    if not lowest_port <= port < 65536:
        raise ValueError(f"port must be in {lowest_port}..65535, got {port}")
    return host.strip("[]"), port


def parse_device_spec(spec: str) -> tuple[str, dict[str, object]]:
    """``"virtual"`` / ``"virtual:amiri2019"`` / ``"serial:PORT[@BAUD]"`` / ``"tcp://HOST:PORT"``.

    Returns
    -------
    kind : {"virtual", "serial", "tcp"}
    options : dict
        ``family`` (virtual), ``port`` and ``baud`` (serial), ``host`` and ``port`` (tcp).

    Examples
    --------
    >>> parse_device_spec("serial:/dev/ttyACM0@115200")
    ('serial', {'port': '/dev/ttyACM0', 'baud': 115200})
    >>> parse_device_spec("tcp://192.168.4.1:5000")
    ('tcp', {'host': '192.168.4.1', 'port': 5000})
    """
    s = spec.strip()
    if s == "virtual" or s.startswith("virtual:"):
        family = s.partition(":")[2] or "amiri2023"
        if family not in ("amiri2023", "amiri2019"):
            raise DeviceSpecError(
                f"device {spec!r}: unknown virtual family {family!r} (amiri2023|amiri2019)"
            )
        return "virtual", {"family": family}
    if s.startswith("serial:"):
        rest = s[len("serial:") :]
        port, at, baud_s = rest.rpartition("@") if "@" in rest else (rest, "", "")
        if not port:
            raise DeviceSpecError(f"device {spec!r}: serial needs a port, e.g. serial:/dev/ttyACM0")
        baud = DEFAULT_BAUD
        if at:
            try:
                baud = int(baud_s)
            except ValueError:
                raise DeviceSpecError(
                    f"device {spec!r}: baud {baud_s!r} is not an integer"
                ) from None
            if baud <= 0:
                raise DeviceSpecError(f"device {spec!r}: baud must be positive")
        return "serial", {"port": port, "baud": baud}
    if s.startswith("tcp://"):
        try:
            host, tcp_port = parse_host_port(s[len("tcp://") :], form="tcp://HOST:PORT")
        except ValueError as exc:
            raise DeviceSpecError(f"device {spec!r}: {exc}") from None
        return "tcp", {"host": host, "port": tcp_port}
    raise DeviceSpecError(
        f"unknown device {spec!r}: expected virtual, serial:PORT[@BAUD] or tcp://HOST:PORT"
    )


def open_device(
    spec: str,
    *,
    counts_per_rev: int = 8192,
    clock: Callable[[], float] = time.monotonic,
    exo: VirtualExoskeleton | None = None,
    lockstep: bool = True,
    rate_hz: float = 1000.0,
    seed: int = 0,
    models: dict[str, JointModel] | None = None,
) -> Device:
    """Open the device a ``--device`` string names.

    Parameters
    ----------
    spec : str
        See :func:`parse_device_spec`.
    counts_per_rev : int
        Encoder resolution of the hardware (the virtual device uses its firmware's).
    clock : callable
        Monotonic seconds (round-trip times; the virtual device's time with ``lockstep``
        off).
    exo : VirtualExoskeleton, optional
        A prepared virtual exoskeleton (``virtual`` only).
    lockstep : bool
        ``virtual`` only: advance the exoskeleton one period per host frame and tell the host
        with a TICK (simulated time, the default); False: its time follows ``clock``.
    rate_hz, seed, models
        ``virtual`` without ``exo``: the exoskeleton's period (the loop's rate), the seed of
        its noise, and joint models replacing the family's (e.g. identified ones).

    Raises
    ------
    DeviceSpecError
        Bad specification.
    LinkError
        The port or host cannot be opened.
    """
    kind, opt = parse_device_spec(spec)
    transport: Transport
    if kind == "virtual":
        if exo is None:
            exo = VirtualExoskeleton(str(opt["family"]), dt=1.0 / rate_hz, models=models,
                                     seed=seed)  # fmt: skip
        transport = VirtualTransport(exo, None if lockstep else clock)
        counts_per_rev = exo.firmware.counts_per_rev
    elif kind == "serial":
        transport = SerialTransport(str(opt["port"]), int(opt["baud"]))  # type: ignore[call-overload]
    else:
        transport = TcpTransport(str(opt["host"]), int(opt["port"]))  # type: ignore[call-overload]
    return Device(transport, counts_per_rev=counts_per_rev, clock=clock)
