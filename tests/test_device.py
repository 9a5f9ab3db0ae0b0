"""Device specs, volts <-> wire, and the byte transports (virtual, TCP, a real pty)."""

from __future__ import annotations

import math
import os
import socket
import threading
import time
import tty
from collections.abc import Iterator

import numpy as np
import pytest

from imrac.hw.device import Device, DeviceSpecError, parse_device_spec
from imrac.hw.protocol import Command, FrameReader, Heartbeat, Packet, Status, encode
from imrac.hw.transport import LinkError, SerialTransport, TcpTransport, VirtualTransport

# --------------------------------------------------------------------------- device specs


@pytest.mark.parametrize(
    ("spec", "kind", "options"),
    [
        ("virtual", "virtual", {"family": "amiri2023"}),
        ("virtual:amiri2019", "virtual", {"family": "amiri2019"}),
        ("serial:/dev/ttyACM0", "serial", {"port": "/dev/ttyACM0", "baud": 1_000_000}),
        ("serial:/dev/ttyUSB0@115200", "serial", {"port": "/dev/ttyUSB0", "baud": 115200}),
        ("tcp://127.0.0.1:5000", "tcp", {"host": "127.0.0.1", "port": 5000}),
        ("tcp://[::1]:5000", "tcp", {"host": "::1", "port": 5000}),
    ],
)
def test_good_device_specs(spec: str, kind: str, options: dict[str, object]) -> None:
    assert parse_device_spec(spec) == (kind, options)


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("", ["unknown device", "virtual", "serial", "tcp"]),
        ("bogus", ["unknown device", "'bogus'"]),
        ("serial:", ["needs a port"]),
        ("serial:/dev/x@fast", ["baud", "'fast'", "integer"]),
        ("serial:/dev/x@0", ["baud", "positive"]),
        ("tcp://host", ["tcp://HOST:PORT"]),
        ("tcp://host:99999", ["port", "1..65535"]),
        ("virtual:nosuch", ["virtual family", "'nosuch'"]),
    ],
)
def test_bad_device_specs_name_the_problem(spec: str, words: list[str]) -> None:
    with pytest.raises(DeviceSpecError) as info:
        parse_device_spec(spec)
    message = str(info.value)
    assert "\n" not in message
    for w in words:
        assert w in message, (w, message)


# ------------------------------------------------------------------- Device over a link


class FakeClock:
    """Monotonic seconds that only move when the test says so."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class SpyTransport:
    """Records every write; hands out the bytes the test queued for reading."""

    description = "spy"

    def __init__(self) -> None:
        self.writes: list[bytes] = []
        self.incoming = bytearray()

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))

    def read(self, timeout_s: float = 0.0) -> bytes:
        data = bytes(self.incoming)
        self.incoming.clear()
        return data

    def close(self) -> None:
        pass


def _commands(spy: SpyTransport) -> list[Packet]:
    reader = FrameReader()
    out = []
    for w in spy.writes:
        for item in reader.feed(w):
            assert isinstance(item, Packet), item
            out.append(item)
    return out


def _expected_duty(v: float) -> int:
    x = min(abs(v), 12.0) / 12.0 * 255.0
    assert abs(x - math.floor(x) - 0.5) > 1e-6, "test values must not sit on a rounding tie"
    return math.floor(x + 0.5)


VOLTS = [3.3, -7.77, 11.99, -0.03]


def test_send_voltage_maps_volts_to_duty_and_direction() -> None:
    spy = SpyTransport()
    dev = Device(spy, counts_per_rev=4096)
    seqs = [dev.send_voltage(VOLTS), dev.send_voltage([0.02, 0.0, -12.0, 12.0], enable=False)]
    packets = _commands(spy)
    assert [p.seq for p in packets] == seqs == [0, 1]
    first, second = (p.message for p in packets)
    assert isinstance(first, Command) and isinstance(second, Command)
    assert first.duty == tuple(_expected_duty(v) for v in VOLTS) == (70, 165, 255, 1)
    assert first.direction == (0, 1, 0, 1)
    assert first.enable is True
    assert second.duty == (0, 0, 255, 255) and second.direction == (0, 0, 1, 0)
    assert second.enable is False
    assert dev.last_command == second


def test_send_voltage_clamps_beyond_the_supply() -> None:
    spy = SpyTransport()
    dev = Device(spy)
    dev.send_voltage([12.5, -13.0, 1e6, -1e9])
    (packet,) = _commands(spy)
    assert isinstance(packet.message, Command)
    assert packet.message.duty == (255, 255, 255, 255)
    assert packet.message.direction == (0, 1, 0, 1)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_send_voltage_refuses_non_finite_and_writes_nothing(bad: float) -> None:
    spy = SpyTransport()
    dev = Device(spy)
    with pytest.raises(ValueError, match="non-finite"):
        dev.send_voltage([0.0, bad, 1.0, 1.0])
    assert spy.writes == []
    assert dev.last_command is None
    # The sequence number was not consumed by the refused command.
    assert dev.heartbeat() == 0


def test_send_voltage_through_the_virtual_exoskeleton() -> None:
    clock = FakeClock()
    dev = Device(VirtualTransport(clock=clock), counts_per_rev=8192, clock=clock)
    seq = dev.send_voltage(VOLTS)
    clock.t += 0.0004
    got = dev.receive()
    assert len(got) == 1
    m = got[0]
    assert m.status.ack_seq == seq
    assert m.status.duty == (70, 165, 255, 1) and m.status.direction == (0, 1, 0, 1)
    assert m.status.faults == 0
    assert m.rtt_s == pytest.approx(0.0004, abs=1e-12)
    np.testing.assert_array_equal(
        m.angles_rad, np.asarray(m.status.counts, dtype=float) * (2 * math.pi / 8192)
    )


def _status(counts: tuple[int, int, int, int], ack: int, faults: int = 0) -> Status:
    return Status(1234, ack, faults, counts, (0, 0, 0, 0), (0, 0, 0, 0))


def test_status_counts_become_angles_and_acks_give_round_trips() -> None:
    clock = FakeClock()
    spy = SpyTransport()
    dev = Device(spy, counts_per_rev=4096, clock=clock)
    seq = dev.heartbeat()
    clock.t += 0.0025
    counts = (1024, -2048, 4096, -1)
    spy.incoming += encode(_status(counts, seq), 7) + encode(_status(counts, 999), 8)
    got = dev.receive()
    assert len(got) == 2
    expected = [c * 2 * math.pi / 4096 for c in counts]
    np.testing.assert_allclose(got[0].angles_rad, expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(got[0].angles_rad[:3], [math.pi / 2, -math.pi, 2 * math.pi])
    assert got[0].rtt_s == pytest.approx(0.0025, abs=1e-12)
    assert got[0].received_s == clock.t
    assert got[1].rtt_s is None  # acknowledges a frame this host never sent
    assert list(dev.errors) == [] and dev.error_count == 0


def test_corrupted_status_goes_to_errors_not_measurements() -> None:
    spy = SpyTransport()
    dev = Device(spy, counts_per_rev=4096)
    good = encode(_status((1, 2, 3, 4), 0), 1)
    bad = bytearray(encode(_status((5, 6, 7, 8), 0), 2))
    bad[10] ^= 0x21
    spy.incoming += bytes(bad) + good
    got = dev.receive()
    assert [m.status.counts for m in got] == [(1, 2, 3, 4)]
    assert len(dev.errors) == 1
    assert dev.errors[0].kind.value in ("crc", "cobs")


def test_a_host_frame_echoed_back_is_an_error() -> None:
    spy = SpyTransport()
    dev = Device(spy)
    spy.incoming += encode(Heartbeat(), 3)
    assert dev.receive() == []
    assert len(dev.errors) == 1 and dev.errors[0].kind.value == "type"


# ----------------------------------------------------------------------------------- TCP


class Server:
    """One-connection TCP server on 127.0.0.1 whose behaviour the test scripts."""

    def __init__(self) -> None:
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.conn: socket.socket | None = None
        self.accepted = threading.Event()
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def _accept(self) -> None:
        self.sock.settimeout(10)
        self.conn, _ = self.sock.accept()
        self.accepted.set()

    def connection(self) -> socket.socket:
        assert self.accepted.wait(10)
        assert self.conn is not None
        return self.conn

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.sock.close()
        self.thread.join(5)


@pytest.fixture
def server() -> Iterator[Server]:
    s = Server()
    yield s
    s.close()


def _read_exactly(t: TcpTransport | SerialTransport, n: int, timeout_s: float = 5.0) -> bytes:
    out = b""
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out += t.read(0.2)
    return out


def test_tcp_round_trip(server: Server) -> None:
    t = TcpTransport("127.0.0.1", server.port)
    try:
        assert t.description == f"tcp://127.0.0.1:{server.port}"
        conn = server.connection()
        payload = bytes(range(256)) * 4
        t.write(payload)
        conn.settimeout(5)
        received = b""
        while len(received) < len(payload):
            chunk = conn.recv(65536)
            assert chunk
            received += chunk
        assert received == payload
        conn.sendall(b"\x00status\x00")
        assert _read_exactly(t, 8) == b"\x00status\x00"
    finally:
        t.close()


@pytest.mark.realtime  # a read timeout is wall time: judged by its lower bound only
def test_tcp_read_timeout_returns_nothing(server: Server) -> None:
    t = TcpTransport("127.0.0.1", server.port)
    try:
        server.connection()
        assert t.read(0.0) == b""
        start = time.monotonic()
        assert t.read(0.15) == b""
        assert time.monotonic() - start >= 0.14
    finally:
        t.close()


def test_tcp_peer_close_raises_link_error(server: Server) -> None:
    t = TcpTransport("127.0.0.1", server.port)
    try:
        server.connection().close()
        with pytest.raises(LinkError, match="closed"):
            t.read(2.0)
    finally:
        t.close()


def test_tcp_to_a_closed_port_raises_link_error() -> None:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(LinkError, match=f"cannot connect to tcp://127.0.0.1:{port}"):
        TcpTransport("127.0.0.1", port, connect_timeout_s=2.0)


# ---------------------------------------------------------------------- serial over a pty


@pytest.fixture
def pty_pair() -> Iterator[tuple[int, str]]:
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    fds = {"master": master, "slave": slave}
    yield master, path
    for fd in fds.values():
        try:
            os.close(fd)
        except OSError:
            pass


def test_serial_over_a_pty_both_ways(pty_pair: tuple[int, str]) -> None:
    master, path = pty_pair
    t = SerialTransport(path, 115200)
    try:
        assert t.description == f"serial:{path}@115200"
        assert t.read(0.0) == b""
        frame = encode(Heartbeat(), 42)
        t.write(frame)
        got = b""
        deadline = time.monotonic() + 5
        while len(got) < len(frame) and time.monotonic() < deadline:
            got += os.read(master, 100)
        assert got == frame
        os.write(master, bytes(range(1, 200)) + b"\x00")
        assert _read_exactly(t, 200) == bytes(range(1, 200)) + b"\x00"
    finally:
        t.close()


def test_serial_nonexistent_port_raises_link_error() -> None:
    with pytest.raises(LinkError, match="cannot open serial port /nonexistent/ttyX"):
        SerialTransport("/nonexistent/ttyX")


@pytest.mark.parametrize("timeout_s", [0.0, 0.2])
def test_serial_vanished_device_raises_link_error(
    pty_pair: tuple[int, str], timeout_s: float
) -> None:
    master, path = pty_pair
    t = SerialTransport(path, 115200)
    try:
        os.write(master, b"\x01\x02")
        assert _read_exactly(t, 2) == b"\x01\x02"
        os.close(master)  # the USB cable is pulled
        # Never "no data yet" forever: every read after the hang-up says the link is gone.
        for _ in range(3):
            with pytest.raises(LinkError):
                t.read(timeout_s)
        with pytest.raises(LinkError):
            t.write(b"\x00")
    finally:
        t.close()


def test_a_noisy_line_is_counted_whole_but_kept_bounded() -> None:
    from imrac.hw.device import MAX_KEPT_ERRORS

    spy = SpyTransport()
    dev = Device(spy)
    n = MAX_KEPT_ERRORS + 250
    for i in range(n):  # every frame corrupted: a long session on a bad cable
        bad = bytearray(encode(_status((i, 0, 0, 0), 0), i % 60000))
        bad[10] ^= 0x21
        spy.incoming += bytes(bad)
        dev.receive()
    assert dev.error_count == n
    assert len(dev.errors) == MAX_KEPT_ERRORS
