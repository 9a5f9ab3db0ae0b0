"""The MCU firmware's behaviour as a state machine, for the virtual exoskeleton.

It follows ``docs/protocol.md``: one STATUS per valid host frame; only a valid COMMAND
refreshes the motor watchdog (HEARTBEAT is a keep-alive and status poll); without a valid
COMMAND for ``watchdog_s`` the outputs go to zero duty and ``WATCHDOG`` is flagged; the e-stop
input forces zero duty and ``ESTOP``; a COMMAND with ``enable`` false applies zero duty; bad
frames set ``BAD_CRC`` / ``BAD_FRAME`` until the next STATUS reports them.  Encoder counts are
the joint angles quantised by ``counts_per_rev`` (an up/down counter started at zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..defaults import SUPPLY_V
from .protocol import (
    NUM_MOTORS,
    Command,
    ErrorKind,
    Fault,
    Heartbeat,
    Packet,
    ProtocolError,
    Status,
)

FloatArray = NDArray[np.float64]

__all__ = ["FirmwareModel"]


def _us(t_s: float) -> int:
    """Seconds -> whole microseconds (rounded: ``int(0.000249 * 1e6)`` is 248)."""
    return round(t_s * 1e6)


@dataclass
class FirmwareModel:
    """The Arduino Mega firmware, minus the hardware.

    Parameters
    ----------
    watchdog_s : float
        Longest time without a valid COMMAND before the outputs are zeroed (50 ms default).
    counts_per_rev : int
        Encoder counts per joint revolution (after quadrature decoding).
    v_max : float
        Supply voltage a full duty delivers, V.
    estop : bool
        The e-stop input (True: pressed, or its wire broken).
    count_offset : list of int
        Added to every encoder's count: fault injection (an encoder glitch); zero normally.

    Examples
    --------
    >>> fw = FirmwareModel()
    >>> st = fw.receive(0.0, Packet(1, Command((255, 0, 0, 0), (1, 0, 0, 0), True)), [0.0] * 4)
    >>> fw.voltage(0.0).tolist()
    [-12.0, 0.0, 0.0, 0.0]
    """

    watchdog_s: float = 0.05
    counts_per_rev: int = 8192
    v_max: float = SUPPLY_V
    estop: bool = False
    count_offset: list[int] = field(default_factory=lambda: [0] * NUM_MOTORS)
    _duty: tuple[int, ...] = field(default=(0,) * NUM_MOTORS, init=False)
    _direction: tuple[int, ...] = field(default=(0,) * NUM_MOTORS, init=False)
    _enabled: bool = field(default=False, init=False)
    _last_command_s: float | None = field(default=None, init=False)
    _pending: int = field(default=0, init=False)
    _ack_seq: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.watchdog_s) and self.watchdog_s > 0):
            raise ValueError(f"watchdog_s must be positive, got {self.watchdog_s!r}")
        if self.counts_per_rev <= 0:
            raise ValueError(f"counts_per_rev must be positive, got {self.counts_per_rev!r}")

    def _faults(self, t_s: float) -> int:
        # Integer microseconds, as the MCU counts: a float comparison of seconds would call
        # a gap of exactly the watchdog time expired at some start times and fresh at others.
        f = 0
        if self._last_command_s is None or _us(t_s) - _us(self._last_command_s) > _us(
            self.watchdog_s
        ):
            f |= Fault.WATCHDOG
        if self.estop:
            f |= Fault.ESTOP
        return int(f)

    def applied(self, t_s: float) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """(duty, direction) actually driven at time ``t_s``: zero under any fault/disable."""
        if self._faults(t_s) or not self._enabled:
            return (0,) * NUM_MOTORS, (0,) * NUM_MOTORS
        return self._duty, self._direction

    def voltage(self, t_s: float) -> FloatArray:
        """Motor voltages (V) the drivers apply at ``t_s``."""
        duty, direction = self.applied(t_s)
        d = np.asarray(duty, dtype=float) / 255.0 * self.v_max
        return np.where(np.asarray(direction) != 0, -d, d)

    def counts(self, angles_rad: ArrayLike) -> tuple[int, ...]:
        """Encoder counts for joint angles (rad)."""
        q = 2.0 * math.pi / self.counts_per_rev
        a = np.asarray(angles_rad, dtype=float).reshape(NUM_MOTORS)
        return tuple(int(v) + o for v, o in zip(np.floor(a / q), self.count_offset, strict=True))

    def receive(
        self, t_s: float, item: Packet | ProtocolError, angles_rad: ArrayLike
    ) -> Status | None:
        """Handle one decoded host frame (or decoding error) at time ``t_s``.

        Returns the STATUS the MCU sends back (None for a bad frame: it is only flagged).
        """
        if isinstance(item, ProtocolError):
            self._pending |= int(Fault.BAD_CRC if item.kind == ErrorKind.CRC else Fault.BAD_FRAME)
            return None
        msg = item.message
        if isinstance(msg, Command):
            self._duty, self._direction = msg.duty, msg.direction
            self._enabled = msg.enable
            self._last_command_s = t_s
        elif not isinstance(msg, Heartbeat):
            self._pending |= int(Fault.BAD_FRAME)  # a STATUS sent to the MCU
            return None
        self._ack_seq = item.seq
        duty, direction = self.applied(t_s)
        status = Status(
            t_us=_us(t_s) % 2**32,
            ack_seq=self._ack_seq,
            faults=self._faults(t_s) | self._pending,
            counts=self.counts(angles_rad),  # type: ignore[arg-type]
            duty=duty,  # type: ignore[arg-type]
            direction=direction,  # type: ignore[arg-type]
        )
        self._pending = 0
        return status
