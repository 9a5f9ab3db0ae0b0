"""The real firmware in the loop: the ATmega2560 ELF in simavr, the virtual leg in Python.

``imrac virtual-device --firmware firmware/build/imrac_exo.elf --pty`` serves
:class:`FirmwareInTheLoop` on a pty, exactly as the Python virtual device: the host's
``imrac run --device serial:<pty>`` talks to the *real* firmware binary (its codec, watchdog,
e-stop input, encoder interrupts, PWM registers) running in an emulated microcontroller.

Division of labour (argued in ``docs/firmware.md``): the C harness ``imrac_simavr``
(``firmware/sim/imrac_simavr.c``) runs the MCU cycle by cycle and owns its pins — it moves the
encoders' A/B lines, drives the e-stop pin, feeds UART0 and reads the duty from the PWM
registers; the joint dynamics stay in Python, the very :class:`~imrac.hw.virtual.VirtualLeg`
the Python virtual device uses, stepped in lock-step with the MCU's cycles over a pipe.  The
comparison with the Python virtual device is then a comparison of firmware and model, not of
two plant implementations.

Each host frame is one period: the frame's bytes go into UART0 at its start; the encoders
move from the counts of the leg's angles now to the counts the leg's present velocity
extrapolates to the period's end, spread evenly over it (a correction at the next period's
start makes up the extrapolation's small error); the MCU runs the period's cycles; the leg
then steps under the mean of the duty the MCU applied during it.  The STATUS bytes the MCU
sent in the period go back to the host, followed by the TICK.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import struct
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..defaults import SUPPLY_V
from ..errors import DeviceError
from ..plants import JointModel
from .protocol import NUM_MOTORS
from .virtual import LockStep, VirtualLeg

__all__ = [
    "F_CPU",
    "AvrHarness",
    "FirmwareInTheLoop",
    "HarnessError",
    "TickReply",
    "find_harness",
]

F_CPU = 16_000_000
"""The Mega 2560's clock, Hz."""

HARNESS_NAME = "imrac_simavr"

CATCH_UP_CYCLES = 400
"""Spacing of the encoder edges that correct the extrapolation at a period's start, cycles:
all four encoders may correct at once, and each edge costs its ISR ~52 cycles; closer edges
would be missed (a real encoder's edges never come that close at walking speeds either)."""

Quad = tuple[int, int, int, int]

_TICK = struct.Struct("<cI4i4iBH")
_REPLY = struct.Struct("<cQ4f4B4BBIIH")


class HarnessError(DeviceError, RuntimeError):
    """The harness is missing, exited, or answered out of protocol."""


@dataclass(frozen=True)
class TickReply:
    """One period's reply (layout: ``firmware/sim/imrac_simavr.c``).

    Attributes
    ----------
    cycle : int
        The MCU's cycle counter at the end of the period.
    mean_duty : tuple of 4 float
        Time average of the signed duty / 255 over the period (+: direction pin LOW).
    duty, direction : tuple of 4 int
        Duty setting and direction pin at the end of the period.
    led : int
        The fault LED (pin 13).
    first_tx_cycle : int or None
        Cycles from the period's start to the first byte UART0 sent in it.
    pc_hits : int
        Times the PC reached the ``count_pc`` address in the period.
    data : bytes
        Bytes UART0 sent in the period.
    """

    cycle: int
    mean_duty: tuple[float, float, float, float]
    duty: Quad
    direction: Quad
    led: int
    first_tx_cycle: int | None
    pc_hits: int
    data: bytes


def find_harness(elf: Path | str) -> Path:
    """The ``imrac_simavr`` binary: ``$IMRAC_SIMAVR``, else next to the ELF (``make -C
    firmware`` builds both into ``firmware/build``), else on ``PATH``.

    Raises
    ------
    HarnessError
        None of these exists.
    """
    env = os.environ.get("IMRAC_SIMAVR")
    candidates = [Path(env)] if env else []
    candidates.append(Path(elf).resolve().parent / HARNESS_NAME)
    found = shutil.which(HARNESS_NAME)
    if found:
        candidates.append(Path(found))
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    raise HarnessError(
        f"no {HARNESS_NAME} next to {elf} nor on PATH: build it with make -C firmware"
    )


class AvrHarness:
    """The firmware running in ``imrac_simavr``, one :meth:`tick` per control period.

    Parameters
    ----------
    elf : path
        The firmware (``firmware/build/imrac_exo.elf``).
    harness : path, optional
        The harness binary (default :func:`find_harness`).
    boot_ms : int
        Simulated time the MCU runs before the first period (``setup()``).
    count_pc : int, optional
        A byte address whose arrivals :attr:`TickReply.pc_hits` counts (profiling).
    min_edge_cycles : int
        Spacing of the catch-up encoder edges at a period's start, cycles.
    """

    def __init__(
        self,
        elf: Path | str,
        harness: Path | str | None = None,
        *,
        boot_ms: int = 20,
        count_pc: int | None = None,
        min_edge_cycles: int = 80,
    ) -> None:
        elf = Path(elf)
        if not elf.is_file():
            raise HarnessError(f"firmware {elf} is not a file")
        exe = Path(harness) if harness is not None else find_harness(elf)
        args = [str(exe), "--boot-ms", str(int(boot_ms))]
        args += ["--min-edge-cycles", str(int(min_edge_cycles))]
        if count_pc is not None:
            args += ["--count-pc", hex(count_pc)]
        args.append(str(elf))
        # stderr to a file: a pipe nobody reads could fill up and stall the harness.
        self._stderr = tempfile.TemporaryFile()
        try:
            self._proc = subprocess.Popen(
                args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr
            )
        except OSError as exc:
            self._stderr.close()
            raise HarnessError(f"cannot start {exe}: {exc}") from None
        self.position: list[int] = [0] * NUM_MOTORS
        """Encoder positions at the end of the last period."""

    def __enter__(self) -> AvrHarness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stderr_text(self) -> str:
        """What the harness wrote to stderr so far."""
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")

    def _ended(self) -> HarnessError:
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            return HarnessError("the harness stopped answering")
        tail = self.stderr_text().strip().splitlines()[-3:]
        return HarnessError(f"the harness ended (exit {self._proc.returncode}): {' | '.join(tail)}")

    def _read(self, n: int) -> bytes:
        assert self._proc.stdout is not None
        data = self._proc.stdout.read(n)
        if data is None or len(data) != n:
            raise self._ended()
        return data

    def _send(self, data: bytes) -> None:
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except (BrokenPipeError, ValueError):
            raise self._ended() from None

    def tick(
        self,
        cycles: int = F_CPU // 1000,
        start: Sequence[int] | None = None,
        end: Sequence[int] | None = None,
        estop: bool = False,
        data: bytes = b"",
    ) -> TickReply:
        """Run one period of ``cycles``; encoders go from ``start`` to ``end`` (default: stay)."""
        s = tuple(self.position if start is None else start)
        e = tuple(s if end is None else end)
        self._send(_TICK.pack(b"T", cycles, *s, *e, int(estop), len(data)) + data)
        op, cycle, *rest = _REPLY.unpack(self._read(_REPLY.size))
        if op != b"R":
            raise HarnessError(f"unexpected reply op {op!r}")
        payload = self._read(rest[15])
        self.position = list(e)
        return TickReply(
            cycle=cycle,
            mean_duty=(rest[0], rest[1], rest[2], rest[3]),
            duty=(rest[4], rest[5], rest[6], rest[7]),
            direction=(rest[8], rest[9], rest[10], rest[11]),
            led=rest[12],
            first_tx_cycle=None if rest[13] == 0xFFFFFFFF else rest[13],
            pc_hits=rest[14],
            data=payload,
        )

    def stats(self) -> dict[str, object]:
        """Totals: cycles, edges, wall_s and per-vector interrupt cycles."""
        self._send(b"S")
        op, n = struct.unpack("<cI", self._read(5))
        if op != b"S":
            raise HarnessError(f"unexpected reply op {op!r}")
        result: dict[str, object] = json.loads(self._read(n))
        return result

    def close(self) -> int:
        """Ask the harness to quit; return its exit status."""
        if self._proc.poll() is None:
            try:
                self._send(b"Q")
            except HarnessError:
                pass
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        for stream in (self._proc.stdin, self._proc.stdout):
            if stream is not None:
                try:
                    stream.close()
                except OSError:
                    pass  # a dead harness: the unflushed request goes nowhere
        self._stderr.close()
        return int(self._proc.returncode)


class FirmwareInTheLoop(LockStep):
    """The real firmware (in simavr) driving the virtual leg, one period per host frame.

    Parameters
    ----------
    elf : path
        The firmware.
    family, dt, models, supply_ripple, seed
        The leg, as :class:`~imrac.hw.virtual.VirtualLeg`; ``dt`` is the period a host frame
        advances (``F_CPU * dt`` whole cycles).
    counts_per_rev : int
        The encoders' counts per joint revolution (x4 decoding).
    v_max : float
        Supply voltage a full duty delivers, V.
    harness : AvrHarness, optional
        A running harness (default: started on ``elf``).
    """

    def __init__(
        self,
        elf: Path | str,
        family: str = "amiri2023",
        dt: float = 1e-3,
        models: dict[str, JointModel] | None = None,
        supply_ripple: float = 0.01,
        seed: int = 0,
        counts_per_rev: int = 8192,
        v_max: float = SUPPLY_V,
        harness: AvrHarness | None = None,
    ) -> None:
        super().__init__()
        cycles = F_CPU * dt
        if not (math.isfinite(cycles) and abs(cycles - round(cycles)) < 1e-6 and cycles >= 1):
            raise ValueError(f"dt = {dt!r} s is not a whole number of 16 MHz cycles")
        if counts_per_rev <= 0:
            raise ValueError(f"counts_per_rev must be positive, got {counts_per_rev!r}")
        self.leg = VirtualLeg(family, dt, models, supply_ripple, seed)
        self.dt = self.leg.dt
        self.cycles = round(cycles)
        self.counts_per_rev = int(counts_per_rev)
        self.v_max = float(v_max)
        self.mcu = (
            harness if harness is not None else AvrHarness(elf, min_edge_cycles=CATCH_UP_CYCLES)
        )
        self._estop = False
        self._last_angles = self.leg.angles_rad.copy()
        self.last_reply: TickReply | None = None
        self._tx = bytearray()  # the MCU's bytes of a frame not complete yet

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.leg.t

    @property
    def estop(self) -> bool:
        """The e-stop pin (True: HIGH, pressed or broken wire)."""
        return self._estop

    @estop.setter
    def estop(self, pressed: bool) -> None:
        self._estop = bool(pressed)

    def _counts(self, angles: np.ndarray) -> list[int]:
        q = 2.0 * math.pi / self.counts_per_rev
        return [int(c) for c in np.floor(angles / q)]

    def run_period(self, data: bytes = b"") -> TickReply:
        """One period of the MCU with ``data`` into its UART, the leg stepped under the duty it
        applied; returns the harness's reply."""
        now = self.leg.angles_rad
        ahead = now + (now - self._last_angles)  # the present velocity, one period on
        reply = self.mcu.tick(self.cycles, self._counts(now), self._counts(ahead),
                              self._estop, data)  # fmt: skip
        self._last_angles = now.copy()
        self.leg.step(np.asarray(reply.mean_duty, dtype=float) * self.v_max)
        self.last_reply = reply
        return reply

    def step_frame(self, frame: bytes) -> bytes:
        """The frame into UART0 at the period's start; the period; the MCU's complete frames.

        A frame the MCU is still sending when the period ends waits for the next period: the
        TICK that follows must not land inside it (the host would see neither), and the host
        should not get it before the MCU has finished sending it.
        """
        self._note_seq(frame)
        self._tx += self.run_period(frame).data
        end = self._tx.rfind(0) + 1
        out = bytes(self._tx[:end])
        del self._tx[:end]
        return out

    def close(self) -> int:
        """Stop the harness."""
        return self.mcu.close()
