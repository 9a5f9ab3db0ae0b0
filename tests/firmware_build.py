"""Build the AVR firmware (``make -C firmware``) and drive it in the simavr harness.

:func:`build_firmware` runs ``make -C firmware`` once per process, under an exclusive lock on
``firmware/build/.lock`` so that concurrent test processes do not build into the same tree at
once. :class:`Harness` speaks the lock-step pipe protocol of ``firmware/sim/imrac_simavr.c``
(its header comment is the specification).
"""

from __future__ import annotations

import fcntl
import functools
import json
import struct
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
FIRMWARE_DIR = REPO / "firmware"
BUILD_DIR = FIRMWARE_DIR / "build"

CYCLES_PER_MS = 16_000
"""ATmega2560 at 16 MHz."""


class FirmwareBuildError(RuntimeError):
    """``make -C firmware`` failed; the message carries its output."""


@dataclass(frozen=True)
class FirmwareBuild:
    """Paths of the build products."""

    elf: Path
    hex: Path
    harness: Path
    make_output: str


@functools.cache
def build_firmware() -> FirmwareBuild:
    """Run ``make -C firmware`` (once per process, under the build lock) and return its products.

    Raises
    ------
    FirmwareBuildError
        If make fails (missing toolchain, compile error, size budget exceeded).
    """
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            proc = subprocess.run(
                ["make", "-C", str(FIRMWARE_DIR)],
                capture_output=True,
                text=True,
                check=False,
            )
        except FileNotFoundError as exc:
            raise FirmwareBuildError(f"make -C firmware: {exc}") from exc
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    output = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise FirmwareBuildError(f"make -C firmware failed ({proc.returncode}):\n{output}")
    return FirmwareBuild(
        elf=BUILD_DIR / "imrac_exo.elf",
        hex=BUILD_DIR / "imrac_exo.hex",
        harness=BUILD_DIR / "imrac_simavr",
        make_output=output,
    )


Quad = tuple[int, int, int, int]

_TICK = struct.Struct("<cI4i4iBH")
_REPLY = struct.Struct("<cQ4f4B4BBIIH")


@dataclass(frozen=True)
class TickReply:
    """One period's reply (see ``firmware/sim/imrac_simavr.c``)."""

    cycle: int
    mean_duty: tuple[float, float, float, float]
    duty: Quad
    direction: Quad
    led: int
    first_tx_cycle: int | None
    pc_hits: int
    data: bytes


class HarnessError(RuntimeError):
    """The harness exited or answered out of protocol."""


class Harness:
    """The firmware running in ``imrac_simavr``, one :meth:`tick` per control period."""

    def __init__(
        self,
        build: FirmwareBuild | None = None,
        *,
        boot_ms: int = 20,
        count_pc: int | None = None,
        min_edge_cycles: int = 80,
        elf: Path | None = None,
    ) -> None:
        build = build or build_firmware()
        args = [str(build.harness), "--boot-ms", str(boot_ms)]
        args += ["--min-edge-cycles", str(min_edge_cycles)]
        if count_pc is not None:
            args += ["--count-pc", hex(count_pc)]
        args.append(str(elf or build.elf))
        # stderr to a file: a pipe nobody reads could fill up and stall the harness.
        self._stderr = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(
            args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr
        )
        self.position: list[int] = [0, 0, 0, 0]
        """Encoder positions at the end of the last period."""

    def __enter__(self) -> Harness:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _read(self, n: int) -> bytes:
        assert self._proc.stdout is not None
        data = self._proc.stdout.read(n)
        if data is None or len(data) != n:
            raise HarnessError(f"harness ended: {self._stderr_tail()}")
        return data

    def _stderr_tail(self) -> str:
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            return "(still running)"
        return f"exit {self._proc.returncode}: {self.stderr_text()[-2000:]}"

    def stderr_text(self) -> str:
        """What the harness wrote to stderr so far."""
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")

    def _send(self, data: bytes) -> None:
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except BrokenPipeError as exc:
            raise HarnessError(f"harness ended: {self._stderr_tail()}") from exc

    def tick(
        self,
        cycles: int = CYCLES_PER_MS,
        start: Sequence[int] | None = None,
        end: Sequence[int] | None = None,
        estop: bool = False,
        data: bytes = b"",
    ) -> TickReply:
        """Run one period of ``cycles``; encoders go from ``start`` to ``end`` (default: stay)."""
        start = tuple(self.position if start is None else start)
        end = tuple(start if end is None else end)
        self._send(_TICK.pack(b"T", cycles, *start, *end, int(estop), len(data)) + data)
        head = self._read(_REPLY.size)
        op, cycle, *rest = _REPLY.unpack(head)
        if op != b"R":
            raise HarnessError(f"unexpected reply op {op!r}")
        mean, duty, direction = tuple(rest[0:4]), tuple(rest[4:8]), tuple(rest[8:12])
        led, first_tx, pc_hits, n = rest[12:16]
        payload = self._read(n)
        self.position = list(end)
        return TickReply(
            cycle=cycle,
            mean_duty=mean,
            duty=duty,
            direction=direction,
            led=led,
            first_tx_cycle=None if first_tx == 0xFFFFFFFF else first_tx,
            pc_hits=pc_hits,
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
                stream.close()
        self._stderr.close()
        return self._proc.returncode
