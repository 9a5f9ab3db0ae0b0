"""The real firmware binary in the loop: the ATmega2560 ELF in simavr driving the virtual leg,
on simulated time, against the same host code as every other device.

The harness-level behaviour (frame handling, pins, interrupts) is ``test_firmware_avr.py``;
here the firmware meets the host's loop, safety layer and controllers, in process and through
``imrac virtual-device --firmware --pty``.
"""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from imrac.experiments import Exercise, GaitExperiment, controller_spec, plan_session
from imrac.hw.avr import FirmwareInTheLoop
from imrac.hw.device import Device, open_device
from imrac.hw.protocol import Command, Fault, FrameReader, Heartbeat, Packet, Status, encode
from imrac.hw.transport import VirtualTransport
from imrac.runtime.loop import LoopConfig, run_realtime
from imrac.runtime.safety import SafetyConfig, SafetyLayer

from .firmware_build import FirmwareBuild, build_firmware
from .test_runtime_e2e import IMRAC, Proc

pytestmark = pytest.mark.firmware


@pytest.fixture(scope="module")
def build() -> FirmwareBuild:
    return build_firmware()


@pytest.fixture
def fil(build: FirmwareBuild) -> Iterator[FirmwareInTheLoop]:
    f = FirmwareInTheLoop(build.elf, seed=2)
    yield f
    assert f.close() == 0


def _plan(controller: str, duration_s: float) -> Any:
    cfg = GaitExperiment(family="amiri2023", controllers=(controller,), duration_s=duration_s)
    return plan_session(
        controller_spec(cfg, controller),
        Exercise(duration_s=duration_s, stride_s=2.5, amplitude=0.5,
                 limits=SafetyConfig().limits),
    )  # fmt: skip


def _walk(device: Device, controller: str = "imrac-zn", duration_s: float = 5.0) -> Any:
    plan = _plan(controller, duration_s)
    return run_realtime(
        device, plan.controller, plan.reference, SafetyLayer(4, SafetyConfig()), LoopConfig(),
    )  # fmt: skip


def _statuses(data: bytes) -> list[Status]:
    return [
        p.message for p in FrameReader().feed(data)
        if isinstance(p, Packet) and isinstance(p.message, Status)
    ]  # fmt: skip


def test_the_firmware_tracks_a_walk_as_the_python_model_does(fil: FirmwareInTheLoop) -> None:
    """5 simulated seconds of IMRAC-ZN walking: the real firmware within 10 % of the Python
    virtual device (same leg, same seed), every period answered in its period."""
    rep = _walk(Device(VirtualTransport(fil)))
    ref = _walk(open_device("virtual", seed=2))
    assert rep.clock == ref.clock == "device"
    assert rep.final_state == "completed", rep.faults
    assert rep.samples == 5000 and rep.faults == [] and rep.rx_errors == 0
    assert rep.stale_periods <= ref.stale_periods + 1
    for joint in ("hip", "knee"):
        a, b = rep.tracking[joint]["rms"], ref.tracking[joint]["rms"]
        assert abs(a - b) <= 0.10 * b, (joint, a, b)


def test_all_four_encoders_count_both_ways_through_the_firmware(fil: FirmwareInTheLoop) -> None:
    """Each motor driven one way, then the other: the firmware's counts follow the leg's angle
    on every joint, up and down (its ISRs, including the port-K pin-change one)."""
    q = 2 * math.pi / fil.counts_per_rev
    seq = answered = 0
    for joint in range(4):
        for direction in (0, 1):
            duty = [0, 0, 0, 0]
            duty[joint] = 15  # walking speeds (a few rad/s), not the unloaded motor's top
            dirs = [0, 0, 0, 0]
            dirs[joint] = direction
            counts = []
            previous = last_aim = math.nan  # the previous phase's: not followed here
            for _ in range(150):
                seq += 1
                cmd = Command(tuple(duty), tuple(dirs), True)  # type: ignore[arg-type]
                at_start = fil.leg.angles_rad[joint]
                # Where the encoder is taken during the period: from the start angle towards
                # the one the present velocity extrapolates to (FirmwareInTheLoop).
                aimed = 2 * at_start - previous
                previous = at_start
                # ... after correcting, at the period's start, the last period's aim.
                before, last_aim = last_aim, aimed
                got = _statuses(fil.lockstep(encode(cmd, seq)))
                answered += len(got)
                for st in got:
                    if st.ack_seq != seq or math.isnan(aimed + before):
                        continue  # held over from the period before (sent late in it)
                    # The count is the leg's angle as the encoder saw it during the period:
                    # between the period's start angle and where the encoder was headed.
                    c = st.counts[joint]
                    lo, hi = min(at_start, aimed, before), max(at_start, aimed, before)
                    assert lo - 2 * q <= c * q <= hi + 2 * q, (joint, direction, c * q, lo, hi)
                    counts.append(c)
            # Over the phase's second half (any reversal done) the count runs the driven way.
            assert len(counts) >= 140  # within their own period (at most a few: the next)
            change = counts[-1] - counts[len(counts) // 2]
            assert (change > 20) if direction == 0 else (change < -20), (joint, change)
    # Every COMMAND answered, in its period or the next.
    answered += len(_statuses(fil.lockstep(encode(Heartbeat(), seq + 1))))
    assert answered >= seq


def test_the_firmware_watchdog_zeroes_the_motors_when_commands_stop(
    fil: FirmwareInTheLoop,
) -> None:
    for seq in range(1, 11):
        fil.lockstep(encode(Command((120, 0, 0, 0), (0, 0, 0, 0), True), seq))
    assert fil.last_reply is not None and fil.last_reply.duty[0] == 120
    duties = []
    for seq in range(11, 80):  # heartbeats only: they do not refresh the watchdog
        got = _statuses(fil.lockstep(encode(Heartbeat(), seq)))
        duties.append(fil.last_reply.duty[0])
    assert got and got[-1].faults & Fault.WATCHDOG and got[-1].duty == (0, 0, 0, 0)
    # Zero within the 50 ms watchdog (and a period), not before ~50 ms.
    cut = duties.index(0)
    assert 45 <= cut <= 52, cut
    assert all(d == 0 for d in duties[cut:])


def test_the_estop_pin_zeroes_within_one_period_while_frames_flow(fil: FirmwareInTheLoop) -> None:
    for seq in range(1, 6):
        fil.lockstep(encode(Command((200, 0, 200, 0), (0, 0, 0, 0), True), seq))
    fil.estop = True
    got = _statuses(fil.lockstep(encode(Command((200, 0, 200, 0), (0, 0, 0, 0), True), 6)))
    assert fil.last_reply is not None and fil.last_reply.duty == (0, 0, 0, 0)
    assert got and got[-1].faults & Fault.ESTOP and got[-1].duty == (0, 0, 0, 0)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*IMRAC, *args], capture_output=True, text=True, timeout=600)


@pytest.fixture
def firmware_pty(build: FirmwareBuild, request: pytest.FixtureRequest) -> Iterator[Proc]:
    extra = tuple(getattr(request, "param", ()))
    d = Proc("virtual-device", "--pty", "--firmware", str(build.elf), *extra)
    assert d.first_line.startswith("/dev/"), d.first_line
    yield d
    assert d.stop() == 0


def test_imrac_run_over_the_pty_to_the_real_firmware(firmware_pty: Proc) -> None:
    """The issue's own words: ``imrac run --device serial:<pty> --controller imrac-zn`` tracks a
    walk for 5 simulated seconds within 10 % of the same run against the Python virtual device
    (both seeded 0, the devices' default)."""
    r = _cli("run", "--device", f"serial:{firmware_pty.first_line}", "--controller", "imrac-zn",
             "--duration", "5", "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["clock"] == "device"  # picked from the TICKs, no flag
    assert out["final_state"] == "completed" and out["samples"] == 5000 and out["faults"] == []
    r = _cli("run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "5",
             "--seed", "0", "--json")  # fmt: skip
    ref = json.loads(r.stdout)
    for joint in ("hip", "knee"):
        a, b = out["tracking"][joint]["rms"], ref["tracking"][joint]["rms"]
        assert abs(a - b) <= 0.10 * b, (joint, a, b)


@pytest.mark.parametrize("firmware_pty", [("--estop-at", "0.5")], indirect=True)
def test_the_estop_pin_over_the_pty_ends_the_run(firmware_pty: Proc) -> None:
    r = _cli("run", "--device", f"serial:{firmware_pty.first_line}", "--controller", "imrac-zn",
             "--duration", "3", "--json")  # fmt: skip
    assert r.returncode == 3, r.stderr
    out = json.loads(r.stdout)
    assert out["final_state"] == "fault"
    assert out["faults"][0]["cause"] == "emergency stop: MCU e-stop input"
    # At 0.5 s after the host's first frame (start-up polls come before the loop's t = 0),
    # seen within a period or two.
    assert 0.49 <= out["faults"][0]["t_s"] <= 0.503


@pytest.mark.parametrize("firmware_pty", [("--corrupt", "0.05", "--seed", "4")], indirect=True)
def test_corrupted_status_frames_are_counted_and_refused(firmware_pty: Proc) -> None:
    r = _cli("run", "--device", f"serial:{firmware_pty.first_line}", "--controller", "imrac-zn",
             "--duration", "2", "--json")  # fmt: skip
    out = json.loads(r.stdout)
    # One in twenty frames corrupted on the wire: each one counted, none obeyed; the periods
    # without a fresh STATUS hold the last output, within the link timeout.
    assert 40 <= out["rx_errors"] <= 180, out["rx_errors"]
    assert out["stale_periods"] >= out["rx_errors"] - 5
    assert r.returncode == 0 and out["final_state"] == "completed", out["faults"]


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--firmware", "/nonexistent.elf"], ["--firmware", "not a file"]),
        (["--firmware", "pyproject.toml"], ["not an ELF"]),
        (["--firmware", "ELF", "--clock", "wall"], ["lock-step"]),
        (["--firmware", "ELF", "--watchdog-ms", "80"], ["--watchdog-ms", "compiled"]),
        (["--firmware", "ELF", "--glitch-at", "1"], ["--glitch-at"]),
        (["--firmware", "ELF", "--harness", "/nonexistent"], ["--firmware", "cannot start"]),
        (["--harness", "/bin/true"], ["--harness", "--firmware"]),
    ],
)
def test_firmware_device_bad_input(
    build: FirmwareBuild, extra: list[str], words: list[str]
) -> None:
    args = [str(build.elf) if a == "ELF" else a for a in extra]
    r = _cli("virtual-device", "--pty", *args)
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert r.stdout == "" and "Traceback" not in r.stderr
    line = r.stderr.strip().splitlines()
    assert len(line) == 1, r.stderr
    for w in words:
        assert w in line[0], (w, line[0])


def test_the_leg_is_the_python_devices_leg(fil: FirmwareInTheLoop) -> None:
    """No second plant: both devices step the same VirtualLeg, so with the motors off both
    stay exactly where gravity and the model leave them."""
    py = open_device("virtual", seed=2)
    for seq in range(1, 51):
        fil.lockstep(encode(Heartbeat(), seq))
        py.heartbeat()
        py.receive()
    exo = py.transport.exo  # type: ignore[attr-defined]
    assert np.array_equal(fil.leg.angles_rad, exo.leg.angles_rad)


def test_a_dead_harness_is_a_clear_error(build: FirmwareBuild) -> None:
    from imrac.hw.avr import HarnessError

    f = FirmwareInTheLoop(build.elf)
    f.lockstep(encode(Heartbeat(), 1))
    f.mcu._proc.kill()  # the emulator crashes
    f.mcu._proc.wait()
    with pytest.raises(HarnessError, match="the harness ended"):
        f.lockstep(encode(Heartbeat(), 2))
    assert f.close() != 0  # killed: its exit status says so
