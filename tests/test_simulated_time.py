"""Simulated time: a simulated device runs lock-step with the loop (one period per host frame,
TICK frames), so a descheduled host cannot let its plant run on; runs are bit-reproducible per
seed; real devices refuse the device clock."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from imrac.cli import main
from imrac.experiments import Exercise, GaitExperiment, controller_spec, plan_session
from imrac.hw.device import Device, open_device
from imrac.hw.protocol import (
    Command,
    FrameReader,
    Heartbeat,
    MsgType,
    Packet,
    Status,
    Tick,
    decode,
    encode,
    frame_len,
)
from imrac.hw.transport import LinkError, VirtualTransport
from imrac.hw.virtual import VirtualExoskeleton
from imrac.runtime.clock import ClockError, DeviceClock
from imrac.runtime.loop import LoopConfig, Sample, run_realtime
from imrac.runtime.safety import SafetyConfig, SafetyLayer

from .cli_helpers import usage_error
from .test_runtime_e2e import IMRAC, Proc

# ------------------------------------------------------------------ the TICK frame


def test_tick_round_trips_and_has_its_documented_length() -> None:
    tick = Tick(t_us=2**40 + 7, period_us=1000, ack_seq=65535)
    frame = encode(tick, 3)
    assert len(frame) == frame_len(MsgType.TICK) == 22  # 4 + 14 + 2, COBS + delimiter
    assert decode(frame) == Packet(3, tick)
    for bad in ({"t_us": -1}, {"period_us": 2**32}, {"ack_seq": 70000}, {"t_us": True}):
        with pytest.raises(ValueError):
            Tick(**{"t_us": 0, "period_us": 1000, "ack_seq": 0, **bad})


def _messages(data: bytes) -> list[Any]:
    return [p.message for p in FrameReader().feed(data) if isinstance(p, Packet)]


def test_lockstep_advances_one_period_per_frame_and_acknowledges_it() -> None:
    exo = VirtualExoskeleton(dt=2e-3)
    out = _messages(exo.lockstep(encode(Heartbeat(), 41)))
    assert [type(m) for m in out] == [Status, Tick]
    assert out[0].t_us == 0 and out[0].ack_seq == 41  # handled at the time it arrived
    assert out[1] == Tick(2000, 2000, 41)  # then one period, announced
    # Half a frame: nothing happens until the rest arrives; an empty frame is no frame.
    frame = encode(Command((10, 0, 0, 0), (0, 0, 0, 0), True), 42)
    assert exo.lockstep(frame[:5]) == b"" and exo.t == pytest.approx(2e-3)
    out = _messages(exo.lockstep(frame[5:] + b"\x00" + encode(Heartbeat(), 43)))
    assert [type(m).__name__ for m in out] == ["Status", "Tick", "Status", "Tick"]
    assert [m.t_us for m in out if isinstance(m, Tick)] == [4000, 6000]
    assert [m.ack_seq for m in out if isinstance(m, Tick)] == [42, 43]
    assert exo.t == 6e-3  # counted in whole periods: no accumulated rounding


# ------------------------------------------------------------------------ the loop


def _plan(duration_s: float = 1.0) -> Any:
    cfg = GaitExperiment(family="amiri2023", controllers=("imrac-zn",), duration_s=duration_s)
    spec = controller_spec(cfg, "imrac-zn")
    return plan_session(
        spec, Exercise(duration_s=duration_s, stride_s=2.5, amplitude=0.5,
                       limits=SafetyConfig().limits),
    )  # fmt: skip


class StallingRecorder:
    """A recorder that keeps the host's loop thread away for ``stall_s`` every ``every``
    samples: what a busy machine does to the loop."""

    def __init__(self, every: int, stall_s: float) -> None:
        self.every, self.stall_s = every, stall_s
        self.samples: list[Sample] = []
        self.events: list[tuple[float, str, str]] = []
        self.failure: str | None = None

    def append(self, sample: Sample) -> None:
        self.samples.append(sample)
        if self.every and sample.k % self.every == self.every - 1:
            time.sleep(self.stall_s)

    def event(self, t_s: float, kind: str, cause: str) -> None:
        self.events.append((t_s, kind, cause))


def _run(seed: int, recorder: StallingRecorder, **cfg: Any) -> Any:
    plan = _plan()
    device = open_device("virtual", seed=seed)
    try:
        return run_realtime(
            device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()),
            LoopConfig(**cfg), recorder=recorder,
        )  # fmt: skip
    finally:
        device.close()


def _rows(rec: StallingRecorder) -> np.ndarray:
    return np.array([
        np.concatenate([[s.k, s.t_s], s.measured_rad, s.command_v, s.voltage_v, s.gains])
        for s in rec.samples
    ])  # fmt: skip


def test_a_stalled_host_does_not_fault_and_changes_nothing_on_device_time() -> None:
    calm, stalled = StallingRecorder(0, 0.0), StallingRecorder(250, 0.12)
    rep_calm = _run(1, calm)
    rep = _run(1, stalled)
    # Four stalls of 120 ms: beyond the 50 ms link timeout and the MCU's watchdog in wall time.
    assert rep.clock == "device" and rep.final_state == "completed", rep.faults
    assert rep.faults == [] and rep.stale_periods == rep_calm.stale_periods
    # The same record, bit for bit: the plant waited for the host.
    assert np.array_equal(_rows(calm), _rows(stalled))
    assert [s.t_s for s in calm.samples[:3]] == [0.0, 0.001, 0.002]


def test_the_seed_is_the_only_source_of_difference() -> None:
    a, b, c = StallingRecorder(0, 0.0), StallingRecorder(0, 0.0), StallingRecorder(0, 0.0)
    _run(3, a)
    _run(3, b)
    _run(4, c)
    assert np.array_equal(_rows(a), _rows(b))
    assert not np.array_equal(_rows(a), _rows(c))  # the supply ripple is seeded


@pytest.mark.realtime
def test_the_same_stall_on_wall_time_is_a_link_fault() -> None:
    """What the device clock prevents: on wall time the plant runs on while the host is away.
    Judged by a lower bound only (a 120 ms stall is at least 120 ms, whatever the load)."""
    plan = _plan()
    transport = VirtualTransport(VirtualExoskeleton(), time.monotonic)  # real-time plant
    device = Device(transport, counts_per_rev=8192)
    rep = run_realtime(
        device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()),
        LoopConfig(clock="wall"), recorder=StallingRecorder(250, 0.12),
    )  # fmt: skip
    assert rep.clock == "wall" and rep.final_state == "fault"
    assert "no fresh measurement" in rep.faults[0]["cause"]


@pytest.mark.realtime
def test_paced_device_time_never_runs_ahead_of_the_wall() -> None:
    plan = _plan(0.4)
    device = open_device("virtual")
    t = time.monotonic()
    rep = run_realtime(
        device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()),
        LoopConfig(pace=1.0),
    )  # fmt: skip
    assert rep.clock == "device" and rep.final_state == "completed"
    assert time.monotonic() - t >= 0.399  # a lower bound: load only makes it slower


def test_a_paced_session_falls_behind_under_stalls_and_never_faults() -> None:
    """The clinic's live display: paced to the wall clock, a stalled host makes the session
    run late (it does not try to catch up by running ahead), never fault."""
    stalled = StallingRecorder(200, 0.15)
    rep = _run(1, stalled, pace=1.0)
    assert rep.clock == "device" and rep.final_state == "completed" and rep.faults == []
    calm = StallingRecorder(0, 0.0)
    _run(1, calm)
    assert np.array_equal(_rows(calm), _rows(stalled))


def test_device_clock_refuses_a_device_that_sends_no_tick() -> None:
    plan = _plan(0.1)
    sent: list[bytes] = []

    class Recording(VirtualTransport):
        def write(self, data: bytes) -> None:
            sent.append(data)
            super().write(data)

    # A device in real time: it never sends a TICK (as a real MCU).
    device = Device(Recording(VirtualExoskeleton(), time.monotonic))
    with pytest.raises(ClockError, match="sends no TICK"):
        run_realtime(
            device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()),
            LoopConfig(clock="device"),
        )  # fmt: skip
    # Nothing but polls and the safe state went out.
    msgs = [decode(f).message for f in sent]
    assert {type(m) for m in msgs} <= {Heartbeat, Command}
    assert all(not m.enable for m in msgs if isinstance(m, Command))


def test_a_period_mismatch_is_refused_before_any_command() -> None:
    plan = _plan(0.1)
    device = Device(VirtualTransport(VirtualExoskeleton(dt=2e-3)))
    with pytest.raises(ClockError, match="2000 µs period"):
        run_realtime(
            device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()),
            LoopConfig(),
        )  # fmt: skip
    assert device.last_command is not None and not device.last_command.enable


def test_a_hung_simulated_device_is_a_lost_link() -> None:
    class Hung(VirtualTransport):
        def read(self, timeout_s: float = 0.0) -> bytes:
            return b""

    device = Device(Hung())
    device.sim_time_us = 0  # as after its first TICK
    device.heartbeat()
    with pytest.raises(LinkError, match="time stopped"):
        DeviceClock(device, stall_s=0.2).sleep_until(0.001)


# ------------------------------------------------------------------------- the CLI


def _samples(db: Path) -> list[tuple[Any, ...]]:
    con = sqlite3.connect(db)
    rows = con.execute("SELECT * FROM samples ORDER BY k").fetchall()
    con.close()
    return [r[1:] for r in rows]  # without the session id


def test_run_is_bit_reproducible_for_a_seed(tmp_path: Path, capsys: Any) -> None:
    dbs = []
    for i, seed in enumerate(("5", "5", "6")):
        db = tmp_path / f"s{i}.db"
        argv = ["run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "0.5",
                "--seed", seed, "--record", str(db), "--json"]  # fmt: skip
        assert main(argv) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["clock"] == "device" and out["final_state"] == "completed"
        dbs.append(_samples(db))
    assert len(dbs[0]) == 500 and dbs[0] == dbs[1]
    assert dbs[0] != dbs[2]


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--seed", "-1"], ["--seed"]),
        (["--seed", "x"], ["--seed", "integer"]),
        (["--clock", "sundial"], ["--clock"]),
    ],
)
def test_run_clock_and_seed_bad_input(argv: list[str], words: list[str], capsys: Any) -> None:
    usage_error(
        capsys, ["run", "--device", "virtual", "--controller", "pd", "--duration", "0.1", *argv],
        *words,
    )  # fmt: skip


def test_seed_is_refused_for_a_device_it_cannot_reach(capsys: Any) -> None:
    usage_error(
        capsys, ["run", "--device", "tcp://127.0.0.1:9", "--controller", "pd", "--seed", "3"],
        "--seed", "virtual",
    )  # fmt: skip


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*IMRAC, *args], capture_output=True, text=True, timeout=300)


def test_a_pty_virtual_device_says_it_is_simulated() -> None:
    d = Proc("virtual-device", "--pty")
    try:
        r = _cli("run", "--device", f"serial:{d.first_line}", "--controller", "imrac-zn",
                 "--duration", "1", "--json")  # fmt: skip
        assert r.returncode == 0, r.stderr
        out = json.loads(r.stdout)
        assert out["clock"] == "device" and out["samples"] == 1000 and out["faults"] == []
    finally:
        assert d.stop() == 0


def test_device_clock_on_a_device_without_ticks_is_bad_input(tmp_path: Path) -> None:
    d = Proc("virtual-device", "--pty", "--clock", "wall")  # stands for a real MCU
    try:
        db = tmp_path / "s.db"
        r = _cli("run", "--device", f"serial:{d.first_line}", "--controller", "pd",
                 "--duration", "1", "--clock", "device", "--record", str(db))  # fmt: skip
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert "sends no TICK" in lines[-1] and "Traceback" not in r.stderr
        assert not db.exists()  # refused before anything was recorded
        r = _cli(
            "excite",
            "--device",
            f"serial:{d.first_line}",
            "--joint",
            "left_hip",
            "--duration",
            "1",
            "--clock",
            "device",
            "--out",
            str(tmp_path / "e.csv"),
        )
        assert r.returncode == 2 and "sends no TICK" in r.stderr, r.stderr
        assert not (tmp_path / "e.csv").exists()
    finally:
        assert d.stop() == 0


def test_a_device_at_another_rate_is_bad_input() -> None:
    d = Proc("virtual-device", "--pty", "--rate", "500")
    try:
        r = _cli("run", "--device", f"serial:{d.first_line}", "--controller", "pd",
                 "--duration", "1")  # fmt: skip
        assert r.returncode == 2 and "2000 µs period" in r.stderr, r.stderr
        r = _cli("run", "--device", f"serial:{d.first_line}", "--controller", "pd",
                 "--duration", "1", "--rate", "500", "--json")  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert json.loads(r.stdout)["samples"] == 500
    finally:
        assert d.stop() == 0


def test_help_names_the_clock() -> None:
    r = subprocess.run([sys.executable, "-m", "imrac", "run", "--help"], capture_output=True,
                       text=True, timeout=60)  # fmt: skip
    assert "--clock" in r.stdout and "--seed" in r.stdout


def test_extra_start_up_polls_change_nothing() -> None:
    """A busy host may need more start-up polls before the device answers; each one is a
    period of the lock-step device with the motors off: the run is the same."""
    plain, polled = StallingRecorder(0, 0.0), StallingRecorder(0, 0.0)
    _run(7, plain)
    plan = _plan()
    device = open_device("virtual", seed=7)
    for _ in range(25):
        device.heartbeat()
        device.receive()
    run_realtime(
        device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()), LoopConfig(),
        recorder=polled,
    )  # fmt: skip
    assert np.array_equal(_rows(plain), _rows(polled))


def test_a_long_run_does_not_grow_its_memory() -> None:
    # Python's count of allocated memory blocks between periods 1,000 and 7,000 of a run on
    # simulated time: per-period bookkeeping that keeps an object per period (the loop once
    # kept two floats a period: +2 blocks per period, 92 B) shows at once.
    plan = _plan(duration_s=8.0)
    blocks: dict[int, int] = {}

    def probe(s: Sample) -> None:
        if s.k in (1000, 7000):
            blocks[s.k] = sys.getallocatedblocks()

    device = open_device("virtual", seed=3)
    try:
        rep = run_realtime(device, plan.controller, plan.reference, SafetyLayer(4),
                           LoopConfig(), on_sample=probe)  # fmt: skip
    finally:
        device.close()
    assert rep.final_state == "completed" and rep.clock == "device"
    per_period = (blocks[7000] - blocks[1000]) / 6000
    assert per_period < 0.02, per_period
