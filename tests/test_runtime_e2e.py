"""End to end through real processes: ``imrac virtual-device --pty`` <-> (``imrac relay``) <->
``imrac run``, over the real serial driver and TCP, with the device's own fault injection."""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from imrac.hw.protocol import Command, FrameReader, Heartbeat, Packet, Status, encode
from imrac.hw.transport import SerialTransport

IMRAC = [sys.executable, "-m", "imrac"]
ENV = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
ESTOP_BIT = 0x2  # protocol Fault.ESTOP


class Proc:
    def __init__(self, *args: str) -> None:
        self.p = subprocess.Popen(
            [*IMRAC, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV
        )
        assert self.p.stdout is not None
        self.first_line = self.p.stdout.readline().strip()
        if not self.first_line:
            err = self.p.stderr.read() if self.p.stderr else ""
            raise AssertionError(f"{args[0]} printed nothing: {err}")

    def stop(self) -> int:
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
        try:
            return self.p.wait(timeout=20)
        finally:
            for f in (self.p.stdout, self.p.stderr):
                if f is not None:
                    f.close()


# A shared CI machine stalls a process now and then for tens of milliseconds: beyond the 50 ms
# link timeout and MCU watchdog.  Tests about other faults give both more room, so that such a
# stall cannot pass for the fault under test; the link-timeout tests keep the default.
ROOM = ("--link-timeout-ms", "250")


@pytest.fixture
def device(request: pytest.FixtureRequest) -> Iterator[Proc]:
    extra = tuple(getattr(request, "param", ()))
    if "--watchdog-ms" not in extra and "--mute-at" not in extra:
        extra = (*extra, "--watchdog-ms", "250")
    d = Proc("virtual-device", "--pty", *extra)
    assert d.first_line.startswith("/dev/"), d.first_line
    yield d
    assert d.stop() == 0


def run(*args: str, timeout: float = 120, room: bool = True) -> tuple[int, dict, str]:
    extra = ROOM if room else ()
    r = subprocess.run(
        [*IMRAC, "run", *args, *extra, "--json"], capture_output=True, text=True, env=ENV,
        timeout=timeout,
    )  # fmt: skip
    out = json.loads(r.stdout) if r.stdout.strip() else {}
    return r.returncode, out, r.stderr


def recorded(db: Path) -> list[sqlite3.Row]:
    con = sqlite3.connect(db)
    con.row_factory = sqlite3.Row
    rows = con.execute("SELECT * FROM samples ORDER BY k").fetchall()
    con.close()
    return rows


def test_walk_over_the_pty_end_to_end(device: Proc, tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    rc, out, err = run(
        "--device", f"serial:{device.first_line}", "--controller", "imrac-zn", "--duration", "3",
        "--record", str(db),
    )  # fmt: skip
    assert rc == 0, (err, out.get("final_state"), out.get("faults"))
    assert out["final_state"] == "completed" and out["samples"] == 3000
    for key in ("p50", "p99", "max"):
        assert out["period_error_us"][key] >= 0
    assert out["faults"] == [] and 0 < out["max_abs_voltage_v"] <= 12.0
    # Tracking on the pty: the same controller as in simulation, half the normal range.
    assert out["tracking"]["hip"]["rms"] < 0.02 and out["tracking"]["knee"]["rms"] < 0.05
    assert out["latency_us"]["p50"] < 5000  # a pty answers within a period or two
    rows = recorded(db)
    assert len(rows) == 3000 and rows[-1]["k"] == 2999
    assert all(0 <= r["duty_left_knee"] <= 255 for r in rows)
    # The measured angle in the store is the one the STATUS carried: multiples of a count.
    q = 2 * 3.141592653589793 / 8192
    assert all(abs(r["measured_left_hip_rad"] / q - round(r["measured_left_hip_rad"] / q)) < 1e-6
               for r in rows[::100])  # fmt: skip


def test_printed_gains_are_stopped_by_the_safety_layer(device: Proc) -> None:
    # The 2023 printed PD gains chatter at ±12 V on the 1 kHz quantised loop (see
    # docs/derivations.md); the speed limit stops it within milliseconds.
    rc, out, _ = run("--device", f"serial:{device.first_line}", "--controller", "imrac-paper",
                     "--duration", "3")  # fmt: skip
    assert rc == 3 and out["final_state"] == "fault"
    assert "rad/s" in out["faults"][0]["cause"] and out["faults"][0]["t_s"] < 0.5


@pytest.mark.parametrize("device", [("--estop-at", "1.5")], indirect=True)
def test_mcu_estop_input_over_the_pty(device: Proc, tmp_path: Path) -> None:
    db = tmp_path / "s.db"
    rc, out, _ = run("--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
                     "--duration", "5", "--record", str(db))  # fmt: skip
    assert rc == 3 and out["faults"][0]["cause"] == "emergency stop: MCU e-stop input"
    rows = recorded(db)
    first = next(i for i, r in enumerate(rows) if r["mcu_faults"] & ESTOP_BIT)
    # Detected in the period whose STATUS first reports it; zero from then on.
    assert rows[first]["faults"] != 0
    assert all(r["duty_left_hip"] == r["duty_left_knee"] == 0 for r in rows[first:])
    assert all(r["faults"] == 0 for r in rows[:first])


@pytest.mark.parametrize("device", [("--vanish-at", "1.5")], indirect=True)
def test_device_disappearing(device: Proc) -> None:
    rc, out, _ = run("--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
                     "--duration", "5")  # fmt: skip
    assert rc == 3 and out["final_state"] == "fault"
    assert out["samples"] < 5000


@pytest.mark.parametrize("device", [("--mute-at", "1.5")], indirect=True)
def test_device_going_silent_is_a_link_timeout(device: Proc) -> None:
    rc, out, _ = run("--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
                     "--duration", "5", room=False)  # fmt: skip
    assert rc == 3 and "link timeout" in out["faults"][0]["cause"]


@pytest.mark.parametrize(
    "device", [("--corrupt", "0.03", "--drop", "0.03", "--seed", "4")], indirect=True
)
def test_corrupted_and_dropped_frames_over_the_pty(device: Proc) -> None:
    rc, out, err = run("--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
                       "--duration", "3")  # fmt: skip
    assert rc == 0, (out.get("faults"), err)
    assert out["rx_errors"] > 10 and out["stale_periods"] > 10


@pytest.mark.parametrize("device", [("--glitch-at", "1.5")], indirect=True)
def test_encoder_glitch_over_the_pty(device: Proc) -> None:
    rc, out, _ = run("--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
                     "--duration", "5")  # fmt: skip
    assert rc == 3 and "rad/s" in out["faults"][0]["cause"]


def _started(p: subprocess.Popen[str]) -> None:
    """Wait for ``imrac run`` to say its signal handlers are in place."""
    assert p.stderr is not None
    line = p.stderr.readline()
    assert line.startswith("imrac run:"), line


def _status_after(port: str, message: Heartbeat | Command, seq: int) -> Status:
    link = SerialTransport(port)
    try:
        link.write(encode(message, seq))
        reader = FrameReader()
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            for item in reader.feed(link.read(0.05)):
                if isinstance(item, Packet) and isinstance(item.message, Status):
                    if item.message.ack_seq == seq:
                        return item.message
    finally:
        link.close()
    raise AssertionError("no STATUS")


# A watchdog of a minute: only an explicit zero command can explain zero duty afterwards.
@pytest.mark.parametrize("device", [("--watchdog-ms", "60000")], indirect=True)
def test_sigterm_stops_the_motors_before_exit(device: Proc) -> None:
    p = subprocess.Popen(
        [*IMRAC, "run", "--device", f"serial:{device.first_line}", "--controller", "imrac-zn",
         "--duration", "600", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    _started(p)
    time.sleep(2.0)
    p.send_signal(signal.SIGTERM)
    stdout, _ = p.communicate(timeout=20)
    assert p.returncode == 0
    out = json.loads(stdout)
    assert out["final_state"] == "stopped" and 0 < out["samples"] < 600_000
    st = _status_after(device.first_line, Heartbeat(), 7)
    assert st.duty == (0, 0, 0, 0) and st.faults & 0x1 == 0  # no watchdog: zeroed by the host


def _tcp_status(sock: socket.socket, reader: FrameReader, seq: int) -> Status:
    deadline = time.monotonic() + 2.0
    sock.settimeout(0.2)
    while time.monotonic() < deadline:
        try:
            data = sock.recv(4096)
        except TimeoutError:
            continue
        for item in reader.feed(data):
            if isinstance(item, Packet) and isinstance(item.message, Status):
                if item.message.ack_seq == seq:
                    return item.message
    raise AssertionError("no STATUS through the relay")


@pytest.mark.parametrize("device", [("--watchdog-ms", "60000")], indirect=True)
@pytest.mark.realtime  # the relay is real hardware (a Pi): its PC-silence timeout is wall time
def test_relay_end_to_end_and_zeroes_on_pc_link_drop(device: Proc) -> None:
    relay = Proc("relay", "--serial", device.first_line, "--listen", "127.0.0.1:0")
    try:
        host, port = relay.first_line.rsplit(":", 1)
        rc, out, err = run("--device", f"tcp://{host}:{port}", "--controller", "imrac-zn",
                           "--duration", "2")  # fmt: skip
        assert rc == 0, (err, out.get("final_state"), out.get("faults"))
        assert out["final_state"] == "completed" and out["samples"] == 2000
        # A PC that commands a motor and then vanishes (connection closed).
        for how in ("close", "silence"):
            s = socket.create_connection((host, int(port)))
            reader = FrameReader()
            s.sendall(encode(Command((40, 0, 0, 0), (0, 0, 0, 0), True), 11))
            st = _tcp_status(s, reader, 11)
            assert st.duty[0] == 40
            if how == "close":
                s.close()
                time.sleep(0.3)
            else:
                time.sleep(0.3)  # silent beyond the relay's 100 ms
                s.close()
            s = socket.create_connection((host, int(port)))
            s.sendall(encode(Heartbeat(), 12))
            st = _tcp_status(s, FrameReader(), 12)
            s.close()
            assert st.duty == (0, 0, 0, 0), how
            assert st.faults & 0x1 == 0  # not the MCU's watchdog: the relay zeroed them
            time.sleep(0.2)
    finally:
        assert relay.stop() == 0


def test_sigusr1_is_an_emergency_stop() -> None:
    p = subprocess.Popen(
        [*IMRAC, "run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "600",
         "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    _started(p)
    time.sleep(1.0)
    p.send_signal(signal.SIGUSR1)
    stdout, _ = p.communicate(timeout=20)
    assert p.returncode == 3
    out = json.loads(stdout)
    assert out["final_state"] == "fault" and out["faults"][0]["cause"].startswith("emergency stop")
