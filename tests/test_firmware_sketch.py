"""The Arduino sketch (``firmware/imrac_exo``) against the Python firmware model.

Two builds with the host g++, in the AVR toolchain's dialect (C++11, no exceptions, no RTTI):

* ``firmware/test_firmware_logic.cpp`` + the firmware logic and codec. Scenarios written here
  (and a seeded random one) are fed to that driver and to :class:`FirmwareModel`; the STATUS
  frames must be byte-identical and the applied duty/direction the same. Hand-written fault
  sequences check that each scenario really exercises what it is named after.
* the sketch itself, ``imrac_exo.ino``, against the mock core and registers in
  ``tests/arduino_mock``: it must compile with ``-Wall -Wextra -Werror``, and
  ``tests/arduino_mock/sketch_smoke.cpp`` runs its ``setup()``/``loop()`` on simulated registers
  (UART0 and its RX/UDRE interrupts, PWM/direction registers, encoder ISRs, e-stop, watchdog).
"""

from __future__ import annotations

import itertools
import math
import random
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from imrac.hw.firmware_model import FirmwareModel
from imrac.hw.protocol import (
    Command,
    Fault,
    FrameReader,
    Heartbeat,
    Message,
    Status,
    cobs_encode,
    crc16,
    decode,
    encode,
)

from .conftest import require

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = ROOT / "firmware"
SKETCH = FIRMWARE / "imrac_exo"
MOCK = ROOT / "tests" / "arduino_mock"
CXXFLAGS = ["-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fno-exceptions"]
CXXFLAGS += ["-fno-rtti", "-O1"]
LOGIC_SOURCES = [SKETCH / "firmware_logic.cpp", SKETCH / "protocol.cpp"]

WD = int(Fault.WATCHDOG)
ESTOP = int(Fault.ESTOP)
BAD_CRC = int(Fault.BAD_CRC)
BAD_FRAME = int(Fault.BAD_FRAME)
WRAP = 2**32  # micros() wraps here

pytestmark = pytest.mark.firmware


def _gxx() -> str:
    gxx = shutil.which("g++")
    require(
        gxx is not None,
        "g++",
        "the firmware sketch test needs a host C++ compiler (scripts/test installs g++)",
    )
    assert gxx is not None
    return gxx


def _build(out: Path, sources: list[Path], *extra: str) -> Path:
    cmd = [_gxx(), *CXXFLAGS, *extra, *map(str, sources), "-o", str(out)]
    build = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert build.returncode == 0, build.stderr
    return out


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fw") / "fwlogic"
    return _build(out, [FIRMWARE / "test_firmware_logic.cpp", *LOGIC_SOURCES], f"-I{SKETCH}")


def _run(exe: Path, script: str) -> list[str]:
    run = subprocess.run(
        [str(exe)], input=script, capture_output=True, text=True, timeout=60, check=False
    )
    assert run.returncode == 0, run.stderr
    return run.stdout.splitlines()


def _model_time(t_us: int) -> float:
    """A float time the model turns back into exactly ``t_us``.

    ``FirmwareModel`` stamps ``int(t_s * 1e6)``, which truncates: ``t_us / 1e6`` alone gives
    back ``t_us - 1`` for about 1 % of integers (249 µs, for one).
    """
    t = t_us / 1e6
    while int(t * 1e6) < t_us:
        t = math.nextafter(t, math.inf)
    return t


@dataclass
class Scenario:
    """Events on the MCU's clock, in absolute µs (the driver sees them mod 2**32)."""

    events: list[tuple[str, Any]] = field(default_factory=list)

    def at(self, t_us: int) -> Scenario:
        self.events.append(("t", t_us))
        return self

    def send(self, data: bytes) -> Scenario:
        self.events.append(("b", data))
        return self

    def cmd(self, seq: int, duty: int = 100, direction: int = 0, enable: bool = True) -> Scenario:
        msg = Command((duty, 255 - duty, duty // 2, 1), (direction, 1 - direction, 0, 1), enable)
        return self.send(encode(msg, seq))

    def hb(self, seq: int) -> Scenario:
        return self.send(encode(Heartbeat(), seq))

    def estop(self, active: bool) -> Scenario:
        self.events.append(("e", active))
        return self

    def angles(self, *rad: float) -> Scenario:
        self.events.append(("angles", rad))
        return self

    def applied(self) -> Scenario:
        self.events.append(("a", None))
        return self

    def script(self, fw: FirmwareModel) -> str:
        out = []
        for kind, arg in self.events:
            if kind == "t":
                out.append(f"t {arg % WRAP}")
            elif kind == "b":
                out.append(f"b {arg.hex()}")
            elif kind == "e":
                out.append(f"e {int(bool(arg))}")
            elif kind == "angles":
                out.append("c " + " ".join(map(str, fw.counts(arg))))
            else:
                out.append("a")
        return "\n".join(out) + "\n"

    def expected(self, fw: FirmwareModel) -> list[str]:
        """What the model says the firmware prints, with a virtual device's STATUS seq."""
        reader = FrameReader()
        t_s, angles, seq, out = 0.0, (0.0,) * 4, 0, []
        for kind, arg in self.events:
            if kind == "t":
                t_s = _model_time(arg)
            elif kind == "e":
                fw.estop = bool(arg)
            elif kind == "angles":
                angles = arg
            elif kind == "b":
                for item in reader.feed(arg):
                    status = fw.receive(t_s, item, angles)
                    if status is not None:
                        out.append("s " + encode(status, seq).hex())
                        seq = (seq + 1) & 0xFFFF
            else:
                duty, direction = fw.applied(t_s)
                out.append(
                    "a " + " ".join(f"{d} {r}" for d, r in zip(duty, direction, strict=True))
                )
        return out


def _statuses(lines: list[str]) -> list[Status]:
    out = []
    for line in lines:
        if line.startswith("s "):
            msg: Message = decode(bytes.fromhex(line[2:])).message
            assert isinstance(msg, Status)
            out.append(msg)
    return out


def _compare(exe: Path, sc: Scenario, watchdog_s: float = 0.05) -> list[str]:
    want = sc.expected(FirmwareModel(watchdog_s=watchdog_s))
    got = _run(exe, sc.script(FirmwareModel(watchdog_s=watchdog_s)))
    assert got == want
    return got


def _corrupt_crc(frame: bytes) -> bytes:
    bad = bytearray(frame)
    bad[-2] ^= 0x20 if bad[-2] != 0x20 else 0x40  # a CRC byte, kept non-zero
    return bytes(bad)


def _raw(version: int, mtype: int, seq: int, payload: bytes) -> bytes:
    """A stuffed frame with a correct CRC around any header and payload."""
    body = bytes([version, mtype, seq & 0xFF, seq >> 8]) + payload
    c = crc16(body)
    return cobs_encode(body + bytes([c & 0xFF, c >> 8])) + b"\x00"


A = " 100 0 155 1 50 0 1 1"  # what Scenario.cmd(duty=100, direction=0) applies
ZERO_APPLIED = "a" + " 0 0" * 4


def _scenarios() -> dict[str, tuple[Scenario, list[int], list[str]]]:
    """name -> (scenario, faults of each STATUS, applied lines), the latter two by hand."""
    status_to_mcu = encode(Status(1, 2, 0, (1, 2, 3, 4), (0,) * 4, (0,) * 4), 77)
    cmd_frame = encode(Command((9, 8, 7, 6), (0, 0, 1, 1), True), 30)
    return {
        "command applied and echoed": (
            Scenario().at(1000).cmd(1).applied().at(2000).cmd(2, 255, 1).applied(),
            [0, 0],
            ["a" + A, "a 255 1 0 0 127 0 1 1"],
        ),
        "boot: heartbeats only, watchdog": (
            Scenario().at(0).hb(1).applied().at(10_000).hb(2).at(200_000).hb(3),
            [WD, WD, WD],
            [ZERO_APPLIED],
        ),
        "watchdog at 50 ms, heartbeat does not refresh it": (
            Scenario()
            .at(0)
            .cmd(1)
            .at(40_000)
            .hb(2)
            .at(50_000)
            .hb(3)
            .applied()
            .at(50_001)
            .applied()
            .hb(4)
            .at(60_000)
            .hb(5)
            .cmd(6)
            .applied(),
            [0, 0, 0, WD, WD, 0],
            ["a" + A, ZERO_APPLIED, "a" + A],
        ),
        "e-stop forces zero and resumes on release": (
            Scenario()
            .at(1000)
            .cmd(1)
            .estop(True)
            .applied()
            .at(2000)
            .cmd(2)
            .hb(3)
            .estop(False)
            .applied()
            .at(3000)
            .hb(4),
            [0, ESTOP, ESTOP, 0],
            [ZERO_APPLIED, "a" + A],
        ),
        "enable false applies zero": (
            Scenario().at(1000).cmd(1).cmd(2, enable=False).applied().cmd(3).applied(),
            [0, 0, 0],
            [ZERO_APPLIED, "a" + A],
        ),
        "bad CRC flagged once, in the next STATUS": (
            Scenario()
            .at(0)
            .cmd(1)
            .at(1000)
            .send(_corrupt_crc(encode(Command((255,) * 4, (1,) * 4, True), 2)))
            .applied()
            .at(2000)
            .hb(3)
            .hb(4),
            [0, BAD_CRC, 0],
            ["a" + A],
        ),
        "garbage and other bad frames flagged BAD_FRAME": (
            Scenario()
            .at(0)
            .cmd(1)
            .send(bytes.fromhex("1337deadbeef00"))  # COBS error
            .hb(2)
            .send(_raw(2, 0x02, 3, b""))  # version
            .send(_raw(1, 0x7F, 4, b""))  # type
            .send(_raw(1, 0x01, 5, bytes(8)))  # length
            .send(_raw(1, 0x01, 6, bytes(9)[:8] + b"\x02"))  # reserved flag: value
            .hb(7)
            .send(status_to_mcu)  # a STATUS sent to the MCU: flagged, not answered
            .send(b"\xaa" * 70 + b"\x00")  # overflow
            .send(_corrupt_crc(encode(Heartbeat(), 8)))
            .hb(9)
            .hb(10),
            [0, BAD_FRAME, BAD_FRAME, BAD_FRAME | BAD_CRC, 0],
            [],
        ),
        "frame split across reads completes at its last byte": (
            Scenario()
            .at(0)
            .cmd(1)
            .at(40_000)
            .send(cmd_frame[:7])
            .at(70_000)
            .applied()
            .send(cmd_frame[7:])
            .applied(),
            [0, 0],
            [ZERO_APPLIED, "a 9 0 8 0 7 1 6 1"],
        ),
        "micros() wrap": (
            Scenario()
            .at(WRAP - 20_000)
            .cmd(1)
            .at(WRAP + 25_000)
            .hb(2)
            .applied()
            .at(WRAP + 30_001)
            .hb(3),
            [0, 0, WD],
            ["a" + A],
        ),
        "stale command stays stale across a full wrap": (
            Scenario().at(1_000_000).cmd(1).at(1_100_000).applied().at(1_000_010 + WRAP).hb(2),
            [0, WD],
            [ZERO_APPLIED],
        ),
        "encoder counts": (
            Scenario()
            .angles(0.5, -0.5, 0.0, 1.0)
            .at(0)
            .hb(1)
            .angles(-100.0, 3.0e-4, -1e-9, 2.0 * math.pi)
            .hb(2),
            [WD, WD],
            [],
        ),
    }


SCENARIOS = _scenarios()


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_logic_matches_model(driver: Path, name: str) -> None:
    sc, faults, applied = SCENARIOS[name]
    got = _compare(driver, sc)
    assert [s.faults for s in _statuses(got)] == faults
    assert [line for line in got if line.startswith("a")] == applied


def test_status_fields_and_seq(driver: Path) -> None:
    sc = Scenario().angles(0.5, -0.5, 0.0, 1.0).at(123_456).hb(0xFFFF).cmd(0, 40, 1)
    st = _statuses(_compare(driver, sc))
    assert [s.t_us for s in st] == [123_456, 123_456]
    assert [s.ack_seq for s in st] == [0xFFFF, 0]
    assert st[0].counts == (651, -652, 0, 1303) and st[1].duty == (40, 215, 20, 1)
    got = _run(driver, sc.script(FirmwareModel()))
    assert [decode(bytes.fromhex(g[2:])).seq for g in got] == [0, 1]


def test_random_sessions_match_model(driver: Path) -> None:
    rng = random.Random(20240611)
    sc = Scenario()
    t, seq = rng.randrange(WRAP), 0
    # No exact 50_000 gap: the model compares float seconds, and (t + 50 ms) - t > 0.05 holds for
    # about half of all start times, so it calls that edge expired where the firmware (integer
    # µs, like the named watchdog scenario at t = 0) does not. 49_999 and 50_001 test the edge.
    gaps = [0, 1, 250, 1000, 10_000, 49_999, 50_001, 80_000, 1_000_000]
    for _ in range(1500):
        t += rng.choice(gaps) if rng.random() < 0.7 else rng.randrange(120_000)
        sc.at(t)
        seq = (seq + rng.choice([1, 1, 1, 2, 500])) & 0xFFFF
        r = rng.random()
        if r < 0.35:
            duty = tuple(rng.randrange(256) for _ in range(4))
            direction = tuple(rng.randrange(2) for _ in range(4))
            sc.send(encode(Command(duty, direction, rng.random() < 0.85), seq))
        elif r < 0.55:
            sc.hb(seq)
        elif r < 0.65:  # a corrupted frame: one random bit of one stuffed byte
            frame = bytearray(encode(Command((1, 2, 3, 4), (0, 1, 0, 1), True), seq))
            frame[rng.randrange(len(frame) - 1)] ^= 1 << rng.randrange(8)
            sc.send(bytes(frame))
        elif r < 0.7:
            sc.send(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80))))
        elif r < 0.8:
            sc.estop(rng.random() < 0.3)
        elif r < 0.9:
            sc.angles(*(rng.uniform(-4.0, 4.0) for _ in range(4)))
        sc.applied()
    got = _compare(driver, sc)
    st = _statuses(got)
    seen = 0
    for s in st:
        seen |= s.faults
    assert seen == WD | ESTOP | BAD_CRC | BAD_FRAME, "the session should reach every fault"
    assert len(st) > 400 and any(s.faults == 0 and any(s.duty) for s in st)


def test_watchdog_define(tmp_path: Path, driver: Path) -> None:
    """-DIMRAC_WATCHDOG_US changes the timeout; the default build is 50 ms."""
    exe = _build(
        tmp_path / "fwlogic20",
        [FIRMWARE / "test_firmware_logic.cpp", *LOGIC_SOURCES],
        f"-I{SKETCH}",
        "-DIMRAC_WATCHDOG_US=20000UL",
    )
    sc = Scenario().at(0).cmd(1).at(20_000).hb(2).at(20_001).hb(3).applied()
    got = _compare(exe, sc, watchdog_s=0.02)
    assert [s.faults for s in _statuses(got)] == [0, 0, WD]
    default = _run(driver, sc.script(FirmwareModel()))
    assert [s.faults for s in _statuses(default)] == [0, 0, 0]


def test_pending_faults_before_status(driver: Path) -> None:
    got = _run(driver, "t 10\nf\nb 1337deadbeef00\nf\nb " + encode(Heartbeat(), 1).hex() + "\nf\n")
    assert got[0] == f"f {WD}" and got[1] == f"f {WD | BAD_FRAME}" and got[3] == f"f {WD}"


def _quad(states: list[int]) -> int:
    """Independent x4 decoding: position in the Gray cycle 00, 01, 11, 10; jumps of 2 count 0."""
    pos = {0: 0, 1: 1, 3: 2, 2: 3}
    steps = {0: 0, 1: 1, 2: 0, 3: -1}
    return sum(steps[(pos[b] - pos[a]) % 4] for a, b in itertools.pairwise(states))


def test_quadrature_decoding(driver: Path) -> None:
    rng = random.Random(3)
    cases = [[0, 1, 3, 2, 0], [0, 2, 3, 1, 0], [0, 3, 0, 3], [1, 2, 1], [2, 2, 2]]
    cases += [[rng.randrange(4) for _ in range(60)] for _ in range(30)]
    got = _run(driver, "".join("q " + " ".join(map(str, c)) + "\n" for c in cases))
    assert got[:5] == ["q 4", "q -4", "q 0", "q 0", "q 0"]
    assert got == [f"q {_quad(c)}" for c in cases]


def test_sketch_compiles_as_cpp(tmp_path: Path) -> None:
    """The .ino itself, as a C++11 translation unit against the mock core, both PWM settings."""
    for pwm in ("0", "1"):
        cmd = [_gxx(), *CXXFLAGS, f"-I{MOCK}", f"-I{SKETCH}", f"-DIMRAC_PWM_31KHZ={pwm}"]
        cmd += ["-x", "c++", "-c", str(SKETCH / "imrac_exo.ino"), "-o", str(tmp_path / "ino.o")]
        build = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert build.returncode == 0, build.stderr


def test_sketch_runs_on_mock_pins(tmp_path: Path) -> None:
    exe = _build(
        tmp_path / "smoke",
        [MOCK / "sketch_smoke.cpp", MOCK / "Arduino.cpp", *LOGIC_SOURCES],
        f"-I{MOCK}",
        f"-I{SKETCH}",
    )
    out = _run(exe, "")
    assert len(out) == 1 and out[0].endswith(" checks, 0 failures"), out
    assert int(out[0].split()[0]) >= 60


def test_single_codec_copy() -> None:
    """The codec lives in the sketch folder (the Arduino IDE builds only that), once."""
    found = sorted(
        str(p.relative_to(FIRMWARE))
        for p in FIRMWARE.rglob("protocol.*")
        if "build" not in p.relative_to(FIRMWARE).parts  # make -C firmware's objects
    )
    assert found == ["imrac_exo/protocol.cpp", "imrac_exo/protocol.h"]
