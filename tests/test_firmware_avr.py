"""The real firmware, built for the ATmega2560 and run in simavr (firmware/sim/imrac_simavr.c).

Everything is timed in simulated MCU cycles (16,000 per ms); no assertion depends on the wall
clock. Each test boots a fresh MCU (20 ms of simulated time before the first period).
"""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from imrac.hw.avr import AvrHarness, TickReply
from imrac.hw.protocol import (
    Command,
    Fault,
    FrameReader,
    Heartbeat,
    Packet,
    ProtocolError,
    Status,
    encode,
)

from .firmware_build import CYCLES_PER_MS, FIRMWARE_DIR, FirmwareBuild, build_firmware, harness

pytestmark = pytest.mark.firmware

PERIOD = CYCLES_PER_MS  # a 1 kHz control period
BYTE = 176  # cycles per UART byte in simavr 1.6 at 1 Mbaud (it counts a parity bit; 8N1: 160)
DUTY = (100, 0, 200, 255)
DIRECTION = (0, 1, 0, 1)


@pytest.fixture(scope="module")
def build() -> FirmwareBuild:
    return build_firmware()


class Link:
    """A harness plus the host's side of the wire: sequence numbers and a frame reader."""

    def __init__(self, build: FirmwareBuild, *, min_edge_cycles: int = 80) -> None:
        self.harness: AvrHarness = harness(build, min_edge_cycles=min_edge_cycles)
        self.reader = FrameReader()
        self.seq = 0
        self.received: list[Packet | ProtocolError] = []

    def frame(self, msg: Command | Heartbeat) -> tuple[int, bytes]:
        self.seq += 1
        return self.seq, encode(msg, self.seq)

    def tick(
        self,
        data: bytes = b"",
        *,
        cycles: int = PERIOD,
        end: Sequence[int] | None = None,
        estop: bool = False,
    ) -> tuple[TickReply, list[Packet | ProtocolError]]:
        reply = self.harness.tick(cycles, end=end, estop=estop, data=data)
        got = self.reader.feed(reply.data)
        self.received += got
        return reply, got

    def statuses(self, got: Sequence[Packet | ProtocolError]) -> list[Status]:
        assert not [g for g in got if isinstance(g, ProtocolError)], got
        out = []
        for g in got:
            assert isinstance(g, Packet) and isinstance(g.message, Status), g
            out.append(g.message)
        return out

    def exchange(
        self,
        msg: Command | Heartbeat,
        periods: int = 3,
        *,
        end: Sequence[int] | None = None,
        estop: bool = False,
    ) -> Status:
        """Send one frame, run `periods` periods; exactly one STATUS, acknowledging it, back."""
        seq, data = self.frame(msg)
        got: list[Packet | ProtocolError] = []
        for i in range(periods):
            got += self.tick(data if i == 0 else b"", end=end, estop=estop)[1]
        (status,) = self.statuses(got)
        assert status.ack_seq == seq
        return status

    def close(self) -> None:
        assert self.harness.close() == 0, self.harness.stderr_text()


@pytest.fixture
def link(build: FirmwareBuild) -> Iterator[Link]:
    lk = Link(build)
    yield lk
    lk.close()


def signed(duty: Sequence[int], direction: Sequence[int]) -> list[float]:
    return [(-d if r else d) / 255 for d, r in zip(duty, direction, strict=True)]


# ---- build ------------------------------------------------------------------------------------


def test_build_products(build: FirmwareBuild) -> None:
    for path in (build.elf, build.hex, build.harness):
        assert path.is_file() and path.stat().st_size > 0, path
    head = build.elf.read_bytes()[:20]
    assert head[:4] == b"\x7fELF"
    assert struct.unpack_from("<H", head, 18)[0] == 83  # EM_AVR
    assert build.hex.read_text().startswith(":")


@pytest.mark.parametrize("source", ["imrac_exo.ino", "firmware_logic.cpp", "protocol.cpp"])
def test_sketch_warnings_are_errors(build: FirmwareBuild, tmp_path: Path, source: str) -> None:
    """The Makefile compiles the sketch's own files with -Wall -Wextra -Werror: a copy with an
    unused parameter (a -Wextra warning) added to one of them does not build."""
    sketch = tmp_path / "imrac_exo"
    shutil.copytree(FIRMWARE_DIR / "imrac_exo", sketch)
    with open(sketch / source, "a") as f:
        f.write("\nvoid imrac_injected_probe(int unused_probe_parameter) {}\n")
    obj = tmp_path / "build" / "sketch" / f"{source}.o"
    make = ["make", "-s", "-C", str(FIRMWARE_DIR), f"SKETCH_DIR={sketch}"]
    make += [f"BUILD={tmp_path / 'build'}", str(obj)]
    proc = subprocess.run(make, capture_output=True, text=True, check=False)
    assert proc.returncode != 0, proc.stdout + proc.stderr
    assert "unused_probe_parameter" in proc.stderr and "-Werror" in proc.stderr, proc.stderr
    assert not obj.exists()


def test_size_within_budgets(build: FirmwareBuild) -> None:
    makefile = (FIRMWARE_DIR / "Makefile").read_text()
    budgets = dict(re.findall(r"^(FLASH_BUDGET|RAM_BUDGET) := (\d+)$", makefile, re.M))
    flash_budget, ram_budget = int(budgets["FLASH_BUDGET"]), int(budgets["RAM_BUDGET"])
    out = subprocess.run(
        ["avr-size", "-A", str(build.elf)], capture_output=True, text=True, check=True
    ).stdout
    sections = {m[1]: int(m[2]) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}
    flash = sections[".text"] + sections[".data"]
    ram = sections[".data"] + sections[".bss"]
    assert 0 < flash <= flash_budget <= 256 * 1024
    assert 0 < ram <= ram_budget <= 8 * 1024
    size = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE_DIR), "size"], capture_output=True, text=True, check=True
    ).stdout
    assert f"flash {flash} B" in size and f"static RAM {ram} B" in size, size


# ---- the harness itself -----------------------------------------------------------------------


def test_harness_rejects_a_bad_op_and_a_bad_elf(build: FirmwareBuild, tmp_path: Path) -> None:
    proc = subprocess.run(
        [str(build.harness), "--boot-ms", "1", str(build.elf)],
        input=b"X",
        capture_output=True,
        check=False,
    )
    assert proc.returncode == 2 and b"bad op" in proc.stderr and proc.stdout == b""
    bogus = tmp_path / "bogus.elf"
    bogus.write_bytes(b"not an elf")
    for elf in (bogus, tmp_path / "missing.elf"):
        proc = subprocess.run(
            [str(build.harness), str(elf)], input=b"", capture_output=True, check=False
        )
        assert proc.returncode == 2 and b"cannot load" in proc.stderr, proc.stderr


def test_harness_timeline_and_stats(link: Link) -> None:
    boot = 20 * CYCLES_PER_MS
    r1, _ = link.tick(cycles=1000)
    r2, _ = link.tick(cycles=PERIOD)
    # The period ends at the first instruction boundary at or after its nominal end.
    assert boot + 1000 <= r1.cycle < boot + 1000 + 8
    assert boot + 1000 + PERIOD <= r2.cycle < boot + 1000 + PERIOD + 8
    assert r1.first_tx_cycle is None and r1.data == b"" and r1.pc_hits == 0
    link.exchange(Heartbeat(), end=(4, 0, 0, -4))
    stats = link.harness.stats()
    assert stats["edges"] == 8
    vectors = stats["vectors"]
    assert isinstance(vectors, dict)
    # INT4/INT5 (encoder 0), PCINT2 (encoder 3, raised by the harness), USART0 RX and UDRE.
    for v in ("5", "6", "11", "25", "26"):
        assert vectors[v]["count"] > 0 and vectors[v]["max_cycles"] > 0, (v, vectors)
    # One RX interrupt per byte or per two (the ISR drains the UART's two-byte FIFO; simavr
    # delivers a host's back-to-back bytes in pairs); one UDRE interrupt per STATUS byte.
    n = len(encode(Heartbeat(), 1))
    assert n / 2 <= vectors["25"]["count"] <= n
    assert vectors["26"]["count"] == 40


def test_uart_input_beyond_the_fifo_is_queued_not_dropped(link: Link) -> None:
    """A 1,000-byte burst in one request: far more than simavr's 64-entry input FIFO and than
    one period carries at 1 Mbaud. The harness feeds the FIFO as it drains, in later periods;
    the firmware keeps up with the continuous 1 Mbaud stream (150 empty frames before a
    HEARTBEAT cost the old Arduino-Serial firmware that HEARTBEAT's STATUS): both HEARTBEATs in
    it, after 300 and 700 delimiters, are answered, in order."""
    s1, hb1 = link.frame(Heartbeat())
    s2, hb2 = link.frame(Heartbeat())
    data = bytes(300) + hb1 + bytes(700) + hb2
    got = link.tick(data)[1]
    periods = 1 + -(-len(data) * BYTE // PERIOD)
    for _ in range(periods):
        got += link.tick()[1]
    assert [st.ack_seq for st in link.statuses(got)] == [s1, s2]
    vectors = link.harness.stats()["vectors"]
    assert isinstance(vectors, dict)
    assert len(data) / 2 <= vectors["25"]["count"] <= len(data)  # USART0_RX_vect
    link.exchange(Heartbeat())


def test_harness_is_deterministic(build: FirmwareBuild) -> None:
    """The same requests give the same replies, byte for byte (nothing depends on wall time)."""

    def run() -> list[TickReply]:
        with harness(build) as h:
            frames = [
                encode(Command(duty=DUTY, direction=DIRECTION, enable=True), 1),
                encode(Heartbeat(), 2),
            ]
            return [
                h.tick(PERIOD, end=(3 * i, -i, 0, i), data=frames[i % 2] if i < 6 else b"")
                for i in range(10)
            ]

    assert run() == run()


def test_count_pc_counts_arrivals(build: FirmwareBuild) -> None:
    """--count-pc at USART0_RX_vect (__vector_25): one arrival per RX interrupt, as the harness's
    vector statistics count them (the ISR takes one or two bytes each)."""
    nm = subprocess.run(["avr-nm", str(build.elf)], capture_output=True, text=True, check=True)
    symbols = {}
    for line in nm.stdout.splitlines():
        fields = line.split()
        if len(fields) == 3:
            symbols[fields[2]] = int(fields[0], 16)
    frame = encode(Heartbeat(), 1)
    with harness(build, count_pc=symbols["__vector_25"]) as h:
        hits = [h.tick(PERIOD, data=frame if i == 0 else b"").pc_hits for i in range(3)]
        vectors = h.stats()["vectors"]
    assert isinstance(vectors, dict)
    assert hits[1:] == [0, 0] and len(frame) / 2 <= hits[0] <= len(frame)
    assert hits[0] == vectors["25"]["count"]


# ---- behaviour of the firmware ------------------------------------------------------------------


def test_heartbeat_gets_exactly_one_status(link: Link) -> None:
    status = link.exchange(Heartbeat(), periods=5)
    assert status.faults & Fault.WATCHDOG  # no COMMAND yet
    assert status.counts == (0, 0, 0, 0)
    assert status.duty == (0, 0, 0, 0)


def test_command_sets_duty_and_direction(link: Link) -> None:
    seq, frame = link.frame(Command(duty=DUTY, direction=DIRECTION, enable=True))
    r0, got0 = link.tick(frame)
    # Outputs and the whole STATUS within the period the COMMAND arrived in (the pins are set
    # before the STATUS is sent); the next period is driven at the commanded duty throughout.
    assert r0.first_tx_cycle is not None
    assert r0.duty == DUTY and r0.direction == DIRECTION and r0.led == 0
    assert len(got0) == 1
    r1, got1 = link.tick()
    assert r1.mean_duty == pytest.approx(signed(DUTY, DIRECTION), abs=1e-6)
    r2, got2 = link.tick()
    (status,) = link.statuses(got0 + got1 + got2)
    assert status.ack_seq == seq
    assert not status.faults & (Fault.WATCHDOG | Fault.ESTOP)
    assert status.duty == DUTY and status.direction == DIRECTION
    assert r2.duty == DUTY and r2.direction == DIRECTION
    assert r2.mean_duty == pytest.approx(signed(DUTY, DIRECTION), abs=1e-6)

    link.exchange(Command(duty=DUTY, direction=DIRECTION, enable=False), periods=2)
    r, _ = link.tick()
    assert r.duty == (0, 0, 0, 0) and r.mean_duty == (0.0, 0.0, 0.0, 0.0)


# The encoder ISRs take ~50 cycles per edge (stats() measures them; test_encoder_isr_cycles).
# The four encoders together are counted without loss up to the rate the sketch's header states
# (test_encoder_edge_rate); the tests below stay well below it.


@pytest.mark.parametrize("k", range(4))
def test_encoder_counts_both_ways(link: Link, k: int) -> None:
    pos = [0, 0, 0, 0]
    for delta, periods in ((+37, 1), (-50, 1), (+100, 2)):
        pos[k] += delta
        link.tick(end=pos, cycles=periods * PERIOD)
        assert link.exchange(Heartbeat()).counts == tuple(pos)


def test_all_encoders_at_once(build: FirmwareBuild) -> None:
    link = Link(build, min_edge_cycles=1000)
    target = (100, -100, 250, -250)
    link.tick(end=target, cycles=40 * PERIOD)  # 700 edges, ~900 cycles apart on average
    assert link.exchange(Heartbeat()).counts == target
    # Catching up on a jump (the host moved the joints between periods) at --min-edge-cycles.
    link.harness.position = [0, 0, 0, 0]
    link.tick(end=(1, -1, 0, 0), cycles=300 * CYCLES_PER_MS)
    assert link.exchange(Heartbeat()).counts == (1, -1, 0, 0)
    assert link.harness.stats()["edges"] == 2 * 700 + 2
    link.close()


def test_watchdog_zeroes_the_outputs_after_50_ms(link: Link) -> None:
    link.exchange(Command(duty=DUTY, direction=DIRECTION, enable=True), periods=2)
    # The COMMAND was applied at about t = 1.2 ms; heartbeats do not feed the watchdog.
    for ms in range(2, 46):
        r, _ = link.tick(link.frame(Heartbeat())[1] if ms % 10 == 0 else b"")
        assert r.duty == DUTY, ms
    for _ in range(46, 56):
        r, _ = link.tick()
    assert r.duty == (0, 0, 0, 0) and r.led == 1
    status = link.exchange(Heartbeat())
    assert status.faults & Fault.WATCHDOG
    assert status.duty == (0, 0, 0, 0)


def test_estop_zeroes_the_outputs_within_one_period(link: Link) -> None:
    link.exchange(Command(duty=DUTY, direction=DIRECTION, enable=True), periods=2)
    assert link.tick()[0].duty == DUTY
    # No frame in this period.
    r, _ = link.tick(estop=True)
    assert r.duty == (0, 0, 0, 0) and r.led == 1
    # Motor 3 ran at -255/255 until the e-stop: its mean duty is minus the fraction of the
    # period before zero duty. A loop pass looks at the pin every few hundred cycles.
    assert 0 < -r.mean_duty[3] * PERIOD < 1_000
    status = link.exchange(Heartbeat(), estop=True)
    assert status.faults & Fault.ESTOP
    assert status.duty == (0, 0, 0, 0)


def test_estop_with_a_frame_in_the_same_period(link: Link) -> None:
    """The e-stop pin goes high while a COMMAND is arriving or being handled (its last byte
    arrives ~17 x 176 cycles into the period; the e-stop at 2,000..6,750 cycles): zero duty
    within 3,000 cycles of it, well within the 1 kHz period (the pin is looked at at the start of
    every pass, before a frame's decode and after it; measured worst ~2,350 cycles, when the
    e-stop comes just as a STATUS is being encoded). Every STATUS sent after the e-stop reports
    it with zero applied duty (the outputs are applied before a STATUS is encoded)."""
    full = Command(duty=(255, 255, 255, 255), direction=(1, 1, 1, 1), enable=True)
    worst = 0.0
    for at in range(2_000, 7_000, 250):
        link.exchange(full, periods=2)
        assert link.tick()[0].mean_duty == (-1.0, -1.0, -1.0, -1.0)
        seq, frame = link.frame(full)
        _, got = link.tick(frame, cycles=at)
        r, g = link.tick(estop=True, cycles=PERIOD - at)
        got += g + link.tick(estop=True)[1]
        assert r.duty == (0, 0, 0, 0) and r.led == 1
        t_zero = -r.mean_duty[3] * (PERIOD - at)  # motor 3 ran at -255/255 until then
        assert 0 < t_zero < 3_000, at
        worst = max(worst, t_zero)
        (status,) = link.statuses(got)
        assert status.ack_seq == seq
        if status.faults & Fault.ESTOP:
            assert status.duty == (0, 0, 0, 0)
        link.exchange(Heartbeat())  # the e-stop released
    assert at + worst < PERIOD
    # From the period's start, with a frame in the same period: zero from the first pass.
    link.exchange(full, periods=2)
    seq, frame = link.frame(full)
    r, got = link.tick(frame, estop=True)
    assert r.duty == (0, 0, 0, 0)
    assert 0 < -r.mean_duty[3] * PERIOD < 1_000
    (status,) = link.statuses(got)
    assert status.ack_seq == seq
    assert status.faults & Fault.ESTOP and status.duty == (0, 0, 0, 0)


def test_corrupted_command_is_refused(link: Link) -> None:
    link.exchange(Command(duty=DUTY, direction=DIRECTION, enable=True), periods=2)
    _, frame = link.frame(Command(duty=(1, 2, 3, 4), direction=(1, 1, 1, 1), enable=True))
    bad = bytearray(frame)
    bad[6] ^= 0x5A  # a payload byte; stays non-zero, so the frame still ends at the delimiter
    assert bad[6] != 0
    r, got = link.tick(bytes(bad))
    assert r.duty == DUTY and r.direction == DIRECTION
    for _ in range(2):
        r, g = link.tick()
        got += g
        assert r.duty == DUTY and r.direction == DIRECTION
    assert got == []  # no STATUS for a refused frame
    status = link.exchange(Heartbeat())
    assert status.faults & (Fault.BAD_CRC | Fault.BAD_FRAME)
    assert status.duty == DUTY and status.direction == DIRECTION


# ---- timing: ISR cost, edge rate, COMMAND streams -------------------------------------------


def _isr_stats(h: AvrHarness) -> dict[str, dict[str, int]]:
    vectors = h.stats()["vectors"]
    assert isinstance(vectors, dict)
    return vectors


def test_encoder_isr_cycles(build: FirmwareBuild) -> None:
    """Every encoder vector (INT0..INT5: vectors 1..6; PCINT2: 11) takes <= 80 cycles per edge
    (measured: 50-52), entry to reti, over isolated edges both ways."""
    with harness(build) as h:
        for k in range(4):
            end = [0, 0, 0, 0]
            end[k] = 40
            h.tick(10 * PERIOD, start=[0, 0, 0, 0], end=end)
            h.tick(10 * PERIOD, start=end, end=[0, 0, 0, 0])
        vectors = _isr_stats(h)
    for v in ("1", "2", "3", "4", "5", "6", "11"):
        assert vectors[v]["count"] == (80 if v == "11" else 40), (v, vectors[v])
        assert vectors[v]["max_cycles"] <= 80, (v, vectors[v])


@pytest.mark.parametrize("steps", [10, 50])
def test_encoder_edge_rate(build: FirmwareBuild, steps: int) -> None:
    """All four encoders at `steps` quadrature steps per 1 ms period each, edges coinciding (the
    harness spreads each encoder's steps the same way), with a COMMAND every period: no count
    lost. 50 steps/ms = 200,000 edges/s together; the sketch's header states the measured limit
    (benchmarks/bench_firmware.py sweeps it)."""
    link = Link(build)
    pos = 0
    for i in range(20):
        nxt = pos + (steps if i < 10 else -steps // 2)
        link.tick(
            link.frame(Command(duty=DUTY, direction=DIRECTION, enable=True))[1], end=[nxt] * 4
        )
        pos = nxt
    link.tick()  # the last STATUS out
    assert link.exchange(Heartbeat()).counts == (pos,) * 4
    link.close()


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize(("k", "steps"), [(3, 89), (3, 107), (0, 145)])
def test_encoder_edge_behind_coinciding_edges_of_the_others(
    build: FirmwareBuild, k: int, steps: int, sign: int
) -> None:
    """Encoder k fast (`steps` per 1 ms period, an odd number: its middle edge is at the
    period's middle), every other encoder one step, at the period's middle too. The higher-
    priority encoder ISRs run first, so k's ISR (PCINT2, last in priority: ~180 cycles later;
    INT4/5 behind INT0-3: ~120) reads its pins only after k's next edge (180, 150, 110 cycles
    on): both channels changed, a double step. It counts 2 in the direction of motion, not 0 (2
    counts lost per period, as FirmwareInTheLoop showed on encoder 3 when the other joints
    jittered by a count mid-period while joint 3 ran at ~90 counts/ms)."""
    link = Link(build)
    end = [sign] * 4
    end[k] = sign * steps
    for i in range(1, 4):
        link.tick(end=[i * e for e in end])
        assert link.exchange(Heartbeat()).counts == tuple(i * e for e in end), i
    link.close()


def _stream(link: Link, n: int, cycles: int) -> tuple[list[TickReply], set[int]]:
    replies, sent, acked = [], set(), set()
    for i in range(n):
        d = 40 + (i * 7) % 180
        seq, frame = link.frame(
            Command(duty=(d, 255 - d, d // 2, 200), direction=(0, 1, i % 2, 1), enable=True)
        )
        sent.add(seq)
        r, got = link.tick(frame, cycles=cycles)
        replies.append(r)
        acked.update(st.ack_seq for st in link.statuses(got))
    for _ in range(3):
        acked.update(st.ack_seq for st in link.statuses(link.tick(cycles=cycles)[1]))
    assert acked == sent, sorted(sent - acked)[:10]
    return replies, acked


def test_1khz_command_stream_fully_answered(link: Link) -> None:
    """A COMMAND every 1 ms for 1 simulated second (the old Arduino-Serial firmware answered 279
    of 400): every one answered, its STATUS started and finished within its own period, and the
    firmware's CPU never saturated (loop passes keep happening)."""
    replies, _ = _stream(link, 1_000, PERIOD)
    assert all(r.first_tx_cycle is not None and r.first_tx_cycle < PERIOD // 2 for r in replies)
    assert all(len(r.data) == 40 for r in replies)


def test_command_stream_at_the_link_rate(link: Link) -> None:
    """COMMAND 17 B + STATUS 40 B per pair: the STATUS direction limits a 1 Mbaud link to one pair
    per 40 byte times (7,040 cycles in simavr, 176 per byte: 2.27 kHz; 6,400 on a real 8N1 line:
    2.5 kHz). A COMMAND every 7,100 cycles for 0.25 simulated s: every one answered."""
    _stream(link, 560, 7_100)


def test_command_burst_answered(link: Link) -> None:
    """20 COMMANDs back to back in one request (340 bytes, 3.7 ms of line time in, while the
    STATUS direction carries one per 7,040 cycles): the STATUS frames queue in the TX ring (six
    slots) and the COMMANDs behind them wait in the RX ring (256 bytes), none dropped: all 20
    answered, in order. (Measured: up to 26 back to back are; beyond that the RX ring
    overflows, as any finite buffer must when the host sends faster than the link returns.)"""
    frames, seqs = b"", []
    for _ in range(20):
        seq, frame = link.frame(Command(duty=DUTY, direction=DIRECTION, enable=True))
        frames += frame
        seqs.append(seq)
    got = link.tick(frames)[1]
    for _ in range(12):
        got += link.tick()[1]
    assert [st.ack_seq for st in link.statuses(got)] == seqs
