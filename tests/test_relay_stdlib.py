"""``imrac relay`` where a Raspberry Pi runs it: the standard library and pyserial, nothing else.

A fresh virtual environment (``python -m venv --without-pip``: no network) holds only pyserial
(copied from this environment: it is pure Python), and the package under test comes from
``PYTHONPATH``.  numpy, scipy, numba and the web stack are not importable there; the relay must
import, parse its command line and forward frames between a pty (the Arduino) and TCP (the PC).
"""

from __future__ import annotations

import importlib.util
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import imrac
from imrac.hw.protocol import Command, FrameReader, Heartbeat, Packet, Status, encode
from imrac.hw.serve import open_pty

SRC = Path(imrac.__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "numba", "fastapi", "sqlalchemy", "pyarrow", "uvicorn")


@pytest.fixture(scope="module")
def pi_python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The interpreter of a venv with only the standard library and pyserial."""
    root = tmp_path_factory.mktemp("pi") / "venv"
    base = getattr(sys, "_base_executable", sys.executable)
    subprocess.run([base, "-m", "venv", "--without-pip", str(root)], check=True, timeout=120)
    python = root / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True, text=True, check=True, env=_env(), timeout=60,
    ).stdout.strip()  # fmt: skip
    spec = importlib.util.find_spec("serial")
    assert spec is not None and spec.submodule_search_locations, "pyserial is a dependency"
    shutil.copytree(next(iter(spec.submodule_search_locations)), Path(site) / "serial")
    return python


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env.pop("VIRTUAL_ENV", None)
    env["PYTHONPATH"] = str(SRC)
    return env


def _py(python: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(python), *args], capture_output=True, text=True, env=_env(), timeout=60
    )


def test_the_environment_has_no_numerics(pi_python: Path) -> None:
    code = f"import importlib.util as u; print([m for m in {HEAVY!r} if u.find_spec(m)])"
    r = _py(pi_python, "-c", code)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    r = _py(pi_python, "-c", "import serial, imrac; print(imrac.__file__)")
    assert r.returncode == 0, r.stderr
    assert Path(r.stdout.strip()).resolve() == SRC / "imrac" / "__init__.py"


def test_relay_imports_and_parses_with_the_standard_library(pi_python: Path) -> None:
    r = _py(pi_python, "-c", "import sys, imrac.hw.relay, imrac.cli; print(sorted(sys.modules))")
    assert r.returncode == 0, r.stderr
    loaded = r.stdout
    assert not [m for m in HEAVY if f"'{m}'" in loaded]
    r = _py(pi_python, "-m", "imrac", "relay", "--help")
    assert r.returncode == 0, r.stderr
    assert "--serial" in r.stdout and "--listen" in r.stdout
    # Bad input is still one line and exit status 2 (the error classes of the numerics,
    # never imported here, are not needed to report it).
    r = _py(pi_python, "-m", "imrac", "relay", "--serial", "/nonexistent", "--listen", "x")
    assert r.returncode == 2 and r.stderr.startswith("imrac: error: --listen"), r.stderr
    r = _py(pi_python, "-m", "imrac", "relay", "--serial", "/nonexistent", "--listen", ":0")
    assert r.returncode == 2, r.stderr


@pytest.fixture
def relay(pi_python: Path) -> Iterator[tuple[int, subprocess.Popen[str], tuple[str, int]]]:
    master, slave, path = open_pty()
    p = subprocess.Popen(
        [str(pi_python), "-m", "imrac", "relay", "--serial", path, "--listen", "127.0.0.1:0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**_env(), "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        assert p.stdout is not None
        line = p.stdout.readline().strip()
        assert line, p.stderr.read() if p.stderr else ""
        host, port = line.rsplit(":", 1)
        yield master, p, (host, int(port))
    finally:
        if p.poll() is None:
            p.kill()
        p.communicate(timeout=20)
        os.close(master)
        os.close(slave)


def _read_frames(fd: int, want: int, timeout_s: float = 5.0) -> list[Packet]:
    reader = FrameReader()
    got: list[Packet] = []
    deadline = time.monotonic() + timeout_s
    while len(got) < want and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.05)
        if ready:
            got += [x for x in reader.feed(os.read(fd, 4096)) if isinstance(x, Packet)]
    return got


def test_relay_forwards_and_zeroes_without_numpy(
    relay: tuple[int, subprocess.Popen[str], tuple[str, int]],
) -> None:
    master, p, addr = relay
    pc = socket.create_connection(addr, timeout=5)
    try:
        # PC -> MCU: a command arrives whole on the serial side.
        pc.sendall(encode(Command((40, 0, 0, 0), (0, 0, 0, 0), True), 11))
        (cmd,) = _read_frames(master, 1)
        assert cmd.seq == 11 and isinstance(cmd.message, Command)
        assert cmd.message.duty == (40, 0, 0, 0)
        # MCU -> PC: the bytes come through as they are.
        status = encode(
            Status(t_us=1, ack_seq=11, counts=(1, 2, 3, 4), faults=0, duty=(40, 0, 0, 0),
                   direction=(0, 0, 0, 0)),
            5,
        )  # fmt: skip
        os.write(master, status)
        pc.settimeout(5)
        data = b""
        while len(data) < len(status):
            data += pc.recv(4096)
        assert data == status
        pc.sendall(encode(Heartbeat(), 12))
        (hb,) = _read_frames(master, 1)
        assert hb.seq == 12 and isinstance(hb.message, Heartbeat)
    finally:
        pc.close()
    # The PC link dropped: the relay commands zero itself (its own sequence numbers).
    (zero,) = _read_frames(master, 1)
    assert isinstance(zero.message, Command) and zero.seq & 0x8000
    assert zero.message.duty == (0, 0, 0, 0) and not zero.message.enable
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=20) == 0
    (last,) = _read_frames(master, 1)  # and once more as it stops
    assert isinstance(last.message, Command) and last.message.duty == (0, 0, 0, 0)
