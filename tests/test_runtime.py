"""The real-time loop in-process, on a simulated clock: deterministic fault injection.

The clock is fake (each period takes no time), the virtual exoskeleton follows the same
clock, and a spy between the device and the exoskeleton records every byte sent, so the
properties "every command within limits" and "after a fault every command is zero" are
checked on the frames themselves, decoded independently of the loop.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from imrac.control import PerJoint
from imrac.experiments import GaitExperiment, joint_controllers
from imrac.hw.device import Device
from imrac.hw.protocol import Command, FrameReader, Packet
from imrac.hw.transport import LinkError, VirtualTransport
from imrac.hw.virtual import VirtualExoskeleton
from imrac.runtime import SafetyConfig, SafetyLayer, SharedFlag
from imrac.runtime.loop import LoopConfig, RunReport, Sample, run_realtime
from imrac.trajectories import gait_reference

DT = 1e-3


class FakeClock:
    """Each period starts exactly on its deadline; work takes no time."""

    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, deadline: float) -> None:
        self.t = max(self.t, deadline)


class Spy:
    """Transport wrapper: records host frames, can corrupt, drop, delay or cut STATUS bytes."""

    def __init__(self, inner: VirtualTransport, clock: FakeClock) -> None:
        self.inner = inner
        self.clock = clock
        self.description = "spy"
        self.sent: list[tuple[float, Packet]] = []
        self._reader = FrameReader()
        self.mutate: Callable[[float, bytes], bytes] | None = None
        self.vanish_at: float | None = None
        self.mute_at: float | None = None
        self.delay_s = 0.0
        self._delayed: list[tuple[float, bytes]] = []

    def _gone(self) -> None:
        if self.vanish_at is not None and self.clock.t >= self.vanish_at:
            raise LinkError("spy: the device vanished")

    def write(self, data: bytes) -> None:
        self._gone()
        for item in self._reader.feed(data):
            assert isinstance(item, Packet), "the host sent a frame that does not decode"
            self.sent.append((self.clock.t, item))
        self.inner.write(data)

    def read(self, timeout_s: float = 0.0) -> bytes:
        self._gone()
        data = self._read()
        if not data and timeout_s > 0:
            self.clock.t += timeout_s  # waited for nothing
        return data

    def _read(self) -> bytes:
        data = self.inner.read(0.0)
        if self.mute_at is not None and self.clock.t >= self.mute_at:
            return b""
        if self.mutate is not None and data:
            data = self.mutate(self.clock.t, data)
        if self.delay_s:
            self._delayed.append((self.clock.t + self.delay_s, data))
            ready = [d for t, d in self._delayed if t <= self.clock.t + 1e-12]
            self._delayed = [(t, d) for t, d in self._delayed if t > self.clock.t + 1e-12]
            return b"".join(ready)
        return data

    def close(self) -> None:
        self.inner.close()

    def commands(self) -> list[tuple[float, Command]]:
        return [(t, p.message) for t, p in self.sent if isinstance(p.message, Command)]


def controller(name: str = "imrac-zn", family: str = "amiri2023") -> PerJoint:
    ctrls, _, _ = joint_controllers(GaitExperiment(family=family), name)
    return PerJoint([ctrls[0], ctrls[1], ctrls[0], ctrls[1]])


def walk(duration_s: float, amplitude: float = 0.5) -> np.ndarray:
    left = gait_reference(duration_s=duration_s, amplitude=amplitude).angles_rad
    right = gait_reference(duration_s=duration_s, amplitude=amplitude, phase_s=1.25).angles_rad
    return np.column_stack([left, right])


def run(
    ref: np.ndarray,
    ctrl: Any = None,
    setup: Callable[[Spy, VirtualExoskeleton], None] | None = None,
    safety: SafetyLayer | None = None,
    **kw: Any,
) -> tuple[RunReport, Spy, list[Sample], VirtualExoskeleton]:
    clock = FakeClock()
    exo = VirtualExoskeleton()
    spy = Spy(VirtualTransport(exo, clock.now), clock)
    if setup is not None:
        setup(spy, exo)
    dev = Device(spy, clock=clock.now)
    samples: list[Sample] = []
    rep = run_realtime(
        dev, ctrl or controller(), ref, safety or SafetyLayer(4), LoopConfig(),
        clock=clock, on_sample=samples.append, **kw,
    )  # fmt: skip
    return rep, spy, samples, exo


def t0_of(spy: Spy) -> float:
    """Loop time zero on the fake clock: the first command goes out at t0."""
    return spy.commands()[0][0]


def assert_limits_and_zero_after_fault(spy: Spy, fault_t: float | None) -> None:
    cmds = spy.commands()
    assert cmds, "no command sent"
    for t, c in cmds:
        assert all(0 <= d <= 255 for d in c.duty) and all(r in (0, 1) for r in c.direction)
        if fault_t is not None and t >= fault_t - 1e-12:
            assert c.duty == (0, 0, 0, 0) and not c.enable, f"non-zero command at {t} after fault"
    # Whatever ended the run, the last frames are the safe state.
    assert cmds[-1][1] == Command((0, 0, 0, 0), (0, 0, 0, 0), False)


def test_walk_completes_within_limits() -> None:
    rep, spy, samples, _exo = run(walk(2.0))
    assert rep.final_state == "completed" and rep.samples == 2000 and not rep.faults
    assert rep.missed_deadlines == 0 and rep.period_error_us["max"] < 1e-3
    assert_limits_and_zero_after_fault(spy, None)
    # Tracks the walk (half the normal range): RMS well below the motion itself (~0.2 rad).
    assert rep.tracking["hip"]["rms"] < 0.02 and rep.tracking["knee"]["rms"] < 0.05
    # The recorded duty is the one sent, the voltage the one the duty encodes.
    for s in samples[:50]:
        v = np.where(np.array(s.direction) == 1, -1.0, 1.0) * np.array(s.duty) / 255 * 12
        assert np.allclose(v, s.voltage_v, atol=12 / 255 / 2 + 1e-12)


def test_nan_setpoint_stops_within_one_period() -> None:
    ref = walk(1.0)
    ref[400:, 1] = np.nan
    rep, spy, samples, _ = run(ref)
    assert rep.final_state == "fault"
    assert rep.faults[0]["cause"].startswith("non-finite")
    t0 = t0_of(spy)
    # Detected in the period the NaN appears, and nothing non-zero was sent from then on.
    assert rep.faults[0]["t_s"] == pytest.approx(0.400, abs=1e-9)
    assert samples[-1].k == 400 and np.all(samples[-1].voltage_v == 0)
    assert_limits_and_zero_after_fault(spy, t0 + 0.400)


class Constant:
    """A stand-in controller that always commands ``value`` volts on every joint."""

    dt = DT

    def __init__(self, value: float) -> None:
        self.value = value

    def initial_state(self, shape: tuple[int, ...]) -> None:
        return None

    def step(self, state: None, r: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, None]:
        return np.full(np.shape(y), self.value), None


def test_out_of_range_command_is_clamped_and_slew_limited() -> None:
    # Full voltage spins these fast joints past the 10 rad/s default within milliseconds, and
    # past the highest limit allowed (20 rad/s) after 9 ms: 8 periods, the top speed allowed.
    ref = np.zeros((8, 4))
    cfg = SafetyConfig(slew_v_per_s=3000.0, max_speed_rad_s=20.0)
    rep, spy, samples, _ = run(ref, Constant(-100.0), safety=SafetyLayer(4, cfg))
    assert rep.final_state == "completed", rep.faults
    # -100 V asked: at most 3 V more per millisecond, never beyond -12 V.
    v = np.array([s.voltage_v for s in samples])
    assert np.all(v >= -12.0) and np.all(np.abs(np.diff(v[:, 0])) <= 3.0 + 1e-9)
    assert v[0, 0] == pytest.approx(-3.0) and v[-1, 0] == pytest.approx(-12.0)
    duties = [c.duty[0] for _, c in spy.commands()[:-3]]
    assert max(duties) == 255 and all(c.direction[0] == 1 for _, c in spy.commands()[:5])


def test_non_finite_command_is_a_fault() -> None:
    rep, spy, _, _ = run(np.zeros((50, 4)), Constant(float("nan")))
    assert rep.final_state == "fault" and rep.faults[0]["cause"] == "non-finite command"
    assert_limits_and_zero_after_fault(spy, t0_of(spy))


# Another thread's request (an event) or another process's (a lock-free flag, the web's).
FLAGS = pytest.mark.parametrize("make_flag", [threading.Event, SharedFlag])


@FLAGS
def test_estop_request_latches_zero(make_flag: Callable[[], Any]) -> None:
    estop = make_flag()
    calls = {"n": 0}

    inner = controller()

    class Trigger:
        dt = DT
        initial_state = inner.initial_state

        def step(self, state: Any, r: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Any]:
            calls["n"] += 1
            if calls["n"] == 200:
                estop.set()
            return inner.step(state, r, y)

    rep, spy, samples, _ = run(walk(1.0), Trigger(), estop=estop)
    assert rep.final_state == "fault" and "emergency stop" in rep.faults[0]["cause"]
    # The request seen at the next period start: that period already sends zero.
    assert rep.faults[0]["t_s"] == pytest.approx(samples[-1].t_s)
    assert_limits_and_zero_after_fault(spy, t0_of(spy) + rep.faults[0]["t_s"])


@FLAGS
def test_stop_request_ends_cleanly_with_motors_off(make_flag: Callable[[], Any]) -> None:
    stop = make_flag()

    inner = controller()

    class Stopper:
        dt = DT
        n = 0
        initial_state = inner.initial_state

        def step(self, state: Any, r: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, Any]:
            Stopper.n += 1
            if Stopper.n == 100:
                stop.set()
            return inner.step(state, r, y)

    rep, spy, _, _ = run(walk(1.0), Stopper(), stop=stop)
    assert rep.final_state == "stopped" and not rep.faults and rep.samples == 99
    assert spy.commands()[-1][1] == Command((0, 0, 0, 0), (0, 0, 0, 0), False)


def test_encoder_glitch_is_an_overspeed_fault_within_one_period() -> None:
    at = {"t": None}

    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        original = exo.write

        def write(data: bytes) -> None:
            if exo.t >= 0.5 and exo.firmware.count_offset[1] == 0:
                exo.firmware.count_offset[1] = 300  # 0.23 rad in one sample
                at["t"] = spy.clock.t
            original(data)

        exo.write = write  # type: ignore[method-assign]

    rep, spy, _samples, _ = run(walk(1.0), setup=setup)
    assert rep.final_state == "fault" and "rad/s" in rep.faults[0]["cause"]
    glitch_loop_t = at["t"] - t0_of(spy)
    # The STATUS carrying the glitch is read one period after it is produced.
    assert 0 <= rep.faults[0]["t_s"] - glitch_loop_t <= DT + 1e-9
    assert_limits_and_zero_after_fault(spy, t0_of(spy) + rep.faults[0]["t_s"])


def test_mcu_estop_input_is_a_fault_at_the_first_status_reporting_it() -> None:
    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        original = exo.write

        def write(data: bytes) -> None:
            exo.firmware.estop = exo.t >= 0.3
            original(data)

        exo.write = write  # type: ignore[method-assign]

    rep, _spy, samples, _ = run(walk(1.0), setup=setup)
    assert rep.final_state == "fault" and (
        rep.faults[0]["cause"] == "emergency stop: MCU e-stop input"
    )
    first = next(s for s in samples if s.mcu_faults & 0x2)
    assert rep.faults[0]["t_s"] == pytest.approx(first.t_s) and first is samples[-1]


def test_silent_device_is_a_link_timeout() -> None:
    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        spy.mute_at = spy.clock.t + 0.4

    rep, spy, _samples, _ = run(walk(1.0), setup=setup)
    assert rep.final_state == "fault" and "link timeout" in rep.faults[0]["cause"]
    mute = 0.4
    # Detected once the 50 ms timeout has passed, within one more period.
    assert mute + 0.05 < rep.faults[0]["t_s"] <= mute + 0.05 + 2 * DT
    # Until then the last safe output is held (the MCU would hold it too).
    assert rep.stale_periods >= 50
    assert_limits_and_zero_after_fault(spy, t0_of(spy) + rep.faults[0]["t_s"])


def test_vanished_device_is_a_link_fault() -> None:
    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        spy.vanish_at = spy.clock.t + 0.25

    rep, _spy, _, _ = run(walk(1.0), setup=setup)
    assert rep.final_state == "fault"
    assert rep.faults[0]["cause"] == "spy: the device vanished"
    assert rep.faults[0]["t_s"] == pytest.approx(0.25, abs=DT)


def test_corrupted_and_dropped_status_frames_are_survived() -> None:
    rng = np.random.default_rng(3)

    def mutate(t: float, data: bytes) -> bytes:
        b = bytearray(data)
        u = rng.random()
        if u < 0.05:
            return b""  # dropped
        if u < 0.10:
            i = int(rng.integers(0, len(b) - 1))
            b[i] ^= 0x10 if b[i] != 0x10 else 0x01
        return bytes(b)

    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        spy.mutate = mutate

    rep, spy, _, _ = run(walk(2.0), setup=setup)
    assert rep.final_state == "completed", rep.faults
    assert rep.rx_errors > 20 and rep.stale_periods > 50
    assert rep.tracking["hip"]["rms"] < 0.03
    assert_limits_and_zero_after_fault(spy, None)


def test_delayed_frames_show_in_the_round_trip() -> None:
    def setup(spy: Spy, exo: VirtualExoskeleton) -> None:
        spy.delay_s = 0.004

    rep, _, _, _ = run(walk(1.0), setup=setup)
    assert rep.final_state == "completed"
    assert 4000 <= rep.latency_us["p50"] <= 5000 + 1e-6


def test_adaptive_gain_beyond_bounds_stops() -> None:
    cfg = SafetyConfig(max_gain=5.0)  # the IMRAC-ZN hip gain K starts at 8.5
    rep, _spy, _, _ = run(walk(0.5), safety=SafetyLayer(4, cfg))
    assert rep.final_state == "fault" and rep.faults[0]["cause"].startswith(
        "adaptive gain left_hip_K"
    )
    assert rep.samples == 1


def test_controller_period_must_match_the_rate() -> None:
    clock = FakeClock()
    dev = Device(VirtualTransport(VirtualExoskeleton(), clock.now), clock=clock.now)
    with pytest.raises(ValueError, match="does not match"):
        run_realtime(dev, controller(), walk(0.1), SafetyLayer(4), LoopConfig(rate_hz=500),
                     clock=clock)  # fmt: skip


def test_default_run_walks_a_minute_where_the_plain_mit_rule_faults() -> None:
    # `imrac run` uses the robust MIT rule unless --plain-mit: on the quantised 1 kHz loop the
    # plain rule lets Λ drift until the derivative term chatters (docs/adaptive.md).
    from imrac.cli import build_parser
    from imrac.cli._runtime import _build_run

    def plan(*extra: str) -> dict[str, Any]:
        args = build_parser().parse_args(
            ["run", "--device", "virtual", "--controller", "imrac-zn", "--duration", "60", *extra]
        )
        return _build_run(args)

    robust = plan()
    rep, spy, _, _ = run(robust["reference"], robust["controller"])
    assert rep.final_state == "completed" and rep.samples == 60_000, rep.faults
    assert rep.tracking["hip"]["rms"] < 0.01 and rep.tracking["knee"]["rms"] < 0.03
    assert_limits_and_zero_after_fault(spy, None)
    plain = plan("--plain-mit")
    rep, _, _, _ = run(plain["reference"], plain["controller"])
    assert rep.final_state == "fault" and "rad/s" in rep.faults[0]["cause"]
    assert 20.0 < rep.faults[0]["t_s"] < 60.0
