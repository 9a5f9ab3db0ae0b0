"""The virtual exoskeleton: the 4-DoF leg model behind the real wire protocol.

Bytes in (host frames), bytes out (STATUS frames), and simulated time advanced explicitly, so
the same host code drives it in tests, behind a pseudo-terminal, or over TCP.  In lock-step
(:meth:`LockStep.lockstep`, the default of every simulated device) each host frame advances the
simulation by exactly one period and a TICK tells the host the new time: the host then runs on
the device's time, whatever its own load.  The firmware's behaviour (watchdog, e-stop, enable,
bad-frame flags) is :class:`FirmwareModel` here, or the real firmware in an emulated
microcontroller (:class:`imrac.hw.avr.FirmwareInTheLoop`); the body is :class:`VirtualLeg`,
:class:`imrac.plants.Exoskeleton` built from the identified joint models (its small-angle
behaviour is exactly theirs).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ..errors import InputError
from ..plants import Exoskeleton, JointModel, preset_family, virtual_leg
from .firmware_model import FirmwareModel
from .protocol import FrameReader, ProtocolError, Tick, decode, encode

FloatArray = NDArray[np.float64]

__all__ = ["LockStep", "VirtualExoskeleton", "VirtualLeg"]


class VirtualLeg:
    """The body: four joints (left hip, left knee, right hip, right knee) on a fixed trunk,
    driven by motor voltages held over each period.

    Parameters
    ----------
    family : str
        Joint-model family (``"amiri2023"`` or ``"amiri2019"``).
    dt : float
        Simulation period, s.
    models : dict, optional
        ``{"hip", "knee"}`` joint models replacing the family's (e.g. identified ones).
    supply_ripple : float
        Relative standard deviation of the voltage the drivers deliver (supply ripple and
        H-bridge drop), drawn afresh each period: 1 % by default; 0 for an ideal driver.
    seed : int
        Seeds the ripple (:func:`numpy.random.default_rng`): a run is reproducible per seed.
    """

    def __init__(
        self,
        family: str = "amiri2023",
        dt: float = 1e-3,
        models: dict[str, JointModel] | None = None,
        supply_ripple: float = 0.01,
        seed: int = 0,
    ) -> None:
        if not (np.isfinite(supply_ripple) and 0 <= supply_ripple <= 0.5):
            raise ValueError(f"supply_ripple must be in [0, 0.5], got {supply_ripple!r}")
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        dt = check_period(dt, InputError, "dt", at_most=0.1)
        models = {**preset_family(family), **(models or {})}
        self._stepper = Exoskeleton(virtual_leg(models["hip"], models["knee"])).discretize(dt)
        self.dt = float(dt)
        self.supply_ripple = float(supply_ripple)
        self._rng = np.random.default_rng(seed)
        self._x = self._stepper.initial_state(1)
        self.steps = 0
        # Compile the leg's kernels now, not during the first control period.
        self._stepper.step(self._x.copy(), np.zeros((1, 4)))

    @property
    def t(self) -> float:
        """Simulated time, s (whole periods counted, time derived: no drift)."""
        return self.steps * self.dt

    @property
    def angles_rad(self) -> FloatArray:
        """True joint angles (rad), ordered LH, LK, RH, RK."""
        return np.asarray(self._stepper.output(self._x)[0])

    def step(self, voltage_v: ArrayLike) -> None:
        """One period with the drivers at ``voltage_v`` (V, LH LK RH RK), ripple added."""
        v = np.asarray(voltage_v, dtype=float).reshape(1, 4)
        # Drawn only while a driver is on: periods with every motor off (a host's start-up
        # polls, however many a busy machine needs) leave the noise stream where it was, so a
        # run is the same for a seed whatever the load.
        if self.supply_ripple and v.any():
            v = v * (1.0 + self.supply_ripple * self._rng.standard_normal(v.shape))
        self._x = self._stepper.step(self._x, v)
        self.steps += 1


class LockStep:
    """Lock-step exchange over :meth:`step_frame`, shared by every simulated device.

    A subclass handles one complete host frame at the current time and advances one period
    (:meth:`step_frame`); this class splits the byte stream into frames and follows each
    period with its TICK.
    """

    dt: float
    last_seq: int
    """``seq`` of the last host frame that decoded (what a TICK acknowledges)."""

    def __init__(self) -> None:
        self._tick_seq = 0
        self._lock_buf = bytearray()
        self.last_seq = 0

    @property
    def t(self) -> float:
        """Simulated time, s."""
        raise NotImplementedError

    def step_frame(self, frame: bytes) -> bytes:
        """Handle one complete frame (delimiter included) and advance one period; return the
        device's bytes for the host."""
        raise NotImplementedError

    @property
    def estop(self) -> bool:
        """The e-stop input (True: pressed, or its wire broken)."""
        raise NotImplementedError

    @estop.setter
    def estop(self, pressed: bool) -> None:
        raise NotImplementedError

    def glitch(self, joint: int, counts: int) -> None:
        """From now on encoder ``joint`` reads ``counts`` more (a slipped encoder)."""
        raise NotImplementedError(f"{type(self).__name__} cannot inject an encoder glitch")

    def _note_seq(self, frame: bytes) -> None:
        try:
            self.last_seq = decode(frame).seq
        except ProtocolError:
            pass  # a frame that does not decode acknowledges nothing new

    @property
    def period_us(self) -> int:
        """The simulation period, whole µs (what a TICK reports)."""
        return round(self.dt * 1e6)

    def tick_frame(self, ack_seq: int) -> bytes:
        """The TICK frame announcing the current simulated time, ending the period of the host
        frame ``ack_seq``."""
        frame = encode(Tick(round(self.t * 1e6), self.period_us, ack_seq), self._tick_seq)
        self._tick_seq = (self._tick_seq + 1) & 0xFFFF
        return frame

    def lockstep(self, data: bytes) -> bytes:
        """Lock-step exchange: each complete frame in ``data`` is handled at the current time
        (its STATUS, if any, is sent), then the simulation advances one period and a TICK with
        the new time follows.  Bytes of an incomplete frame wait for the rest.

        Returns the bytes for the host (STATUS and TICK frames, in order).

        Examples
        --------
        >>> from imrac.hw.protocol import Heartbeat
        >>> exo = VirtualExoskeleton()
        >>> [type(p.message).__name__ for p in FrameReader().feed(exo.lockstep(encode(
        ...     Heartbeat(), 0)))], exo.t
        (['Status', 'Tick'], 0.001)
        """
        self._lock_buf += data
        out = bytearray()
        while True:
            end = self._lock_buf.find(0)
            if end < 0:
                return bytes(out)
            frame = bytes(self._lock_buf[: end + 1])
            del self._lock_buf[: end + 1]
            if frame == b"\x00":
                continue  # an empty frame (a flush): nothing was received
            out += self.step_frame(frame)
            out += self.tick_frame(self.last_seq)


class VirtualExoskeleton(LockStep):
    """The virtual leg behind the firmware's behaviour (:class:`FirmwareModel`).

    Parameters
    ----------
    family : str
        Joint-model family (``"amiri2023"`` or ``"amiri2019"``).
    dt : float
        Simulation period, s (the motor voltage is held over it, like the PWM driver).
    firmware : FirmwareModel, optional
        Default: 50 ms watchdog, 8192 counts per revolution, 12 V.
    models : dict, optional
        ``{"hip", "knee"}`` joint models replacing the family's (e.g. identified ones).
    supply_ripple : float
        Relative standard deviation of the drivers' voltage (see :class:`VirtualLeg`).
    seed : int
        Seeds the ripple: a run is reproducible per seed.

    Examples
    --------
    >>> from imrac.hw.protocol import Command, FrameReader
    >>> exo = VirtualExoskeleton()
    >>> exo.write(encode(Command((0, 0, 0, 0), (0, 0, 0, 0), True), 1))
    >>> [p.message.ack_seq for p in FrameReader().feed(exo.read())]
    [1]
    """

    def __init__(
        self,
        family: str = "amiri2023",
        dt: float = 1e-3,
        firmware: FirmwareModel | None = None,
        models: dict[str, JointModel] | None = None,
        supply_ripple: float = 0.01,
        seed: int = 0,
    ) -> None:
        super().__init__()
        self.leg = VirtualLeg(family, dt, models, supply_ripple, seed)
        self.dt = self.leg.dt
        self.firmware = firmware if firmware is not None else FirmwareModel()
        self._reader = FrameReader()
        self._out = bytearray()
        self._seq = 0

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.leg.t

    @property
    def angles_rad(self) -> FloatArray:
        """True joint angles (rad), ordered LH, LK, RH, RK."""
        return self.leg.angles_rad

    @property
    def estop(self) -> bool:
        """The e-stop input (True: pressed, or its wire broken)."""
        return self.firmware.estop

    @estop.setter
    def estop(self, pressed: bool) -> None:
        self.firmware.estop = bool(pressed)

    def glitch(self, joint: int, counts: int) -> None:
        """From now on encoder ``joint`` reads ``counts`` more (a slipped encoder)."""
        self.firmware.count_offset[joint] = counts

    def write(self, data: bytes) -> None:
        """Bytes from the host; every complete frame is handled at the current time."""
        for item in self._reader.feed(data):
            if not isinstance(item, ProtocolError):
                self.last_seq = item.seq
            status = self.firmware.receive(self.t, item, self.angles_rad)
            if status is not None:
                self._out += encode(status, self._seq)
                self._seq = (self._seq + 1) & 0xFFFF

    def read(self) -> bytes:
        """Bytes waiting for the host (the STATUS frames sent so far)."""
        data = bytes(self._out)
        self._out.clear()
        return data

    def advance(self, periods: int = 1) -> None:
        """Let ``periods`` simulation periods pass with the voltages the firmware applies."""
        for _ in range(periods):
            self.leg.step(self.firmware.voltage(self.t))

    def step_frame(self, frame: bytes) -> bytes:
        """Handle one frame at the current time, then advance one period (lock-step)."""
        self.write(frame)
        out = self.read()
        self.advance(1)
        return out
