"""Build the AVR firmware (``make -C firmware``) for the tests that run it in the simavr harness.

:func:`build_firmware` runs ``make -C firmware`` once per process, under an exclusive lock on
``firmware/build/.lock`` so that concurrent test processes do not build into the same tree at
once. The harness client is :class:`imrac.hw.avr.AvrHarness` (the pipe protocol of
``firmware/sim/imrac_simavr.c``, whose header comment is the specification); :func:`harness`
opens one on the build's products.
"""

from __future__ import annotations

import fcntl
import functools
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imrac.hw.avr import AvrHarness

from .conftest import require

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
    tools = ("make", "avr-gcc", "avr-objcopy", "cc")
    missing = [t for t in tools if shutil.which(t) is None]
    if not Path("/usr/include/simavr/sim_avr.h").exists():
        missing.append("libsimavr-dev")
    require(not missing, "the AVR toolchain", f"missing {', '.join(missing)} (scripts/test "
            "installs gcc-avr, avr-libc, binutils-avr, simavr, libsimavr-dev)")  # fmt: skip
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


def harness(build: FirmwareBuild | None = None, **kwargs: Any) -> AvrHarness:
    """The built firmware in the built harness (``imrac.hw.avr.AvrHarness``); ``kwargs`` go to it
    (``boot_ms``, ``count_pc``, ``min_edge_cycles``)."""
    build = build or build_firmware()
    return AvrHarness(build.elf, build.harness, **kwargs)
