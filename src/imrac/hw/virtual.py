"""The virtual exoskeleton: the 4-DoF leg model behind the real wire protocol.

Bytes in (host frames), bytes out (STATUS frames), and simulated time advanced explicitly, so
the same host code drives it in tests, behind a pseudo-terminal, or over TCP.  The firmware's
behaviour (watchdog, e-stop, enable, bad-frame flags) is :class:`FirmwareModel`; the body is
:class:`imrac.plants.Exoskeleton` built from the identified joint models (its small-angle
behaviour is exactly theirs).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..plants._joint import JointModel, preset_family
from ..plants._leg import Exoskeleton, virtual_leg
from .firmware_model import FirmwareModel
from .protocol import FrameReader, encode

FloatArray = NDArray[np.float64]

__all__ = ["VirtualExoskeleton"]


class VirtualExoskeleton:
    """Four joints (left hip, left knee, right hip, right knee) on a fixed trunk.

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
    ) -> None:
        models = {**preset_family(family), **(models or {})}
        self._stepper = Exoskeleton(virtual_leg(models["hip"], models["knee"])).discretize(dt)
        self.dt = float(dt)
        self.firmware = firmware if firmware is not None else FirmwareModel()
        self._x = self._stepper.initial_state(1)
        self._reader = FrameReader()
        self._out = bytearray()
        self._seq = 0
        self.t = 0.0
        # Compile the leg's kernels now, not during the first control period.
        self._stepper.step(self._x.copy(), np.zeros((1, 4)))

    @property
    def angles_rad(self) -> FloatArray:
        """True joint angles (rad), ordered LH, LK, RH, RK."""
        return np.asarray(self._stepper.output(self._x)[0])

    def write(self, data: bytes) -> None:
        """Bytes from the host; every complete frame is handled at the current time."""
        for item in self._reader.feed(data):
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
            v = self.firmware.voltage(self.t)[None, :]
            self._x = self._stepper.step(self._x, v)
            self.t += self.dt
