"""The fixed-rate control loop: device in, simulation's controller, safety layer, device out.

Every period ``k`` (deadline ``t0 + k T`` on the loop's clock):

1. wait for the deadline: on wall time (a real device) sleep, then spin the last fraction of a
   millisecond; on the device's time (a simulated device, :class:`~imrac.runtime.clock.
   DeviceClock`) wait for the TICK that reaches it;
2. read every STATUS that arrived; the newest gives the joint angles, its ``ack_seq`` the
   round-trip time of the command it answers; MCU fault bits (its e-stop input, watchdog,
   over-current) become safety faults;
3. the controller — the very object the simulator uses — steps on (reference, angles);
4. the safety layer decides the voltage (clamp, slew, range-of-motion tiers, speed, gains,
   link timeout; any fault latches 0 V);
5. the command goes out as duty + direction; the sample is handed to the recorder.

A fault ends the run (after the zero command) unless ``stop_on_fault`` is off; a stop request
(Ctrl-C, SIGTERM, the clinician's stop) ends it too.  Either way the motors are commanded to
zero, drivers disabled, before :func:`run_realtime` returns.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..hw.device import Device, Measurement
from ..hw.protocol import JOINTS, NUM_MOTORS
from ..hw.protocol import Fault as McuFault
from ..hw.transport import LinkError
from ..metrics import RunningPercentiles, RunningTracking, json_value
from .clock import (
    Clock,
    ClockError,
    DeviceClock,
    LoopClock,
    check_clock_mode,
    check_pace,
    device_clock_serves,
)
from .flag import Flag
from .safety import Fault, SafetyLayer

FloatArray = NDArray[np.float64]

__all__ = [
    "Clock",
    "ClockError",
    "DeviceClock",
    "LoopConfig",
    "Recorder",
    "RunReport",
    "Sample",
    "gain_names",
    "run_realtime",
]


@dataclass(frozen=True)
class LoopConfig:
    """Settings of :func:`run_realtime`.

    Parameters
    ----------
    rate_hz : float
        Control rate; the controller's period must be ``1 / rate_hz``.
    startup_timeout_s : float
        Longest wait for the device's first STATUS before the run is abandoned (wall time).
    stop_on_fault : bool
        End the run at the first fault (after commanding zero).
    clock : {"auto", "wall", "device"}
        ``auto``: the device's simulated time if it sends TICKs (a simulated device), else
        wall time; ``device``: simulated time, refused (:class:`ClockError`, before any
        command) for a device that sends no TICK; ``wall``: wall time whatever the device.
    pace : float, optional
        On the device's time, at most this many simulated seconds per wall second (1.0 for
        a live display); None: as fast as the device goes.
    """

    rate_hz: float = 1000.0
    startup_timeout_s: float = 2.0
    stop_on_fault: bool = True
    clock: str = "auto"
    pace: float | None = None

    def __post_init__(self) -> None:
        check_clock_mode(self.clock)
        check_pace(self.pace)
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= 10_000):
            raise ValueError(f"rate must be in (0, 10000] Hz, got {self.rate_hz!r}")
        if not (math.isfinite(self.startup_timeout_s) and self.startup_timeout_s > 0):
            raise ValueError("startup_timeout_s must be positive")


@dataclass(frozen=True)
class Sample:
    """One control period as recorded (SI units; joints LH, LK, RH, RK)."""

    k: int
    t_s: float
    desired_rad: FloatArray
    measured_rad: FloatArray
    command_v: FloatArray
    voltage_v: FloatArray
    duty: tuple[int, ...]
    direction: tuple[int, ...]
    gains: FloatArray
    faults: int
    mcu_faults: int


class Recorder(Protocol):
    """Where samples go (:class:`imrac.store.SessionRecorder` writes them to the database)."""

    def append(self, sample: Sample) -> None:
        """Record one period (must not block the loop)."""
        ...

    def event(self, t_s: float, kind: str, cause: str) -> None:
        """Record a fault, warning or note."""
        ...

    @property
    def failure(self) -> str | None:
        """Why recording failed, or None: read every period (must be cheap); a failure is a
        fault (motors to zero), since a session whose record is being lost must not go on."""
        ...


@dataclass
class RunReport:
    """What a real-time run did (``imrac run --json``)."""

    samples: int
    missed_deadlines: int
    period_error_us: dict[str, float]
    latency_us: dict[str, float]
    faults: list[dict[str, Any]]
    warnings: list[dict[str, Any]]
    max_abs_voltage_v: float
    final_state: str
    """``completed``, ``fault``, ``stopped`` (stop request) or ``no_device``."""
    clock: str
    tracking: dict[str, dict[str, float]]
    stale_periods: int
    rx_errors: int
    rate_hz: float
    duration_s: float
    device: str
    gain_names: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        out: dict[str, Any] = json_value(self.__dict__)
        return out


def _gain_reader(controller: Any) -> tuple[list[str], Callable[[Any], FloatArray]]:
    """Names of the adaptive gains and a cheap reader of them from the controller's state.

    For a :class:`~imrac.control.PerJoint` of adaptive controllers the gains are read straight
    from each joint's state vector; otherwise from ``probe`` (without the reference model's
    output ``theta_m``, which is not a gain)."""
    subs = getattr(controller, "controllers", None)
    if subs and len(subs) == NUM_MOTORS and all(hasattr(c, "gain_names") for c in subs):
        names = [f"{JOINTS[j]}_{n}" for j, c in enumerate(subs) for n in c.gain_names]

        def read(state: Any) -> FloatArray:
            return np.concatenate([np.asarray(s.gains).reshape(-1) for s in state])

        return names, read
    probe = getattr(controller, "probe", None)
    if probe is None:
        return [], lambda _state: np.zeros(0)
    first = {
        n: np.atleast_1d(np.asarray(v, dtype=float))
        for n, v in sorted(probe(controller.initial_state((NUM_MOTORS,))).items())
        if n != "theta_m"
    }
    names = [f"{n}[{j}]" for n, v in first.items() for j in range(v.size)]

    def read_probe(state: Any) -> FloatArray:
        g = probe(state)
        if not first:
            return np.zeros(0)
        return np.concatenate([np.atleast_1d(np.asarray(g[n], dtype=float)) for n in first])

    return names, read_probe


def gain_names(controller: Any) -> list[str]:
    """Names of the gains :func:`run_realtime` records each period, e.g. ``left_hip_K``.

    Examples
    --------
    >>> from imrac.control import PD, PerJoint
    >>> gain_names(PerJoint([PD(1.0, 2.0)] * 4))
    []
    """
    return _gain_reader(controller)[0]


def _percentiles(h: RunningPercentiles) -> dict[str, float]:
    return {"p50": h.percentile(50), "p99": h.percentile(99), "max": h.max}


_MCU_FAULTS = (
    (McuFault.ESTOP, "emergency stop: MCU e-stop input"),
    (McuFault.WATCHDOG, "MCU watchdog: no valid command reached it in time"),
    (McuFault.OVERCURRENT, "MCU over-current"),
)


def _tracking(acc: RunningTracking) -> dict[str, Any]:
    """``{hip, knee}`` pooled over both legs, plus each joint, in rad."""
    if acc.n == 0:
        nan = {"me": float("nan"), "ae": float("nan"), "rms": float("nan")}
        return {"hip": nan, "knee": nan, "joints": {j: nan for j in JOINTS}}
    out: dict[str, Any] = {}
    for name, cols in (("hip", [0, 2]), ("knee", [1, 3])):
        tm = acc.metrics(cols)
        out[name] = {"me": float(tm.me), "ae": float(tm.ae), "rms": float(tm.rms)}
    every = acc.metrics()
    out["joints"] = {
        j: {"me": float(every.me[i]), "ae": float(every.ae[i]), "rms": float(every.rms[i])}
        for i, j in enumerate(JOINTS)
    }
    return out


def run_realtime(
    device: Device,
    controller: Any,
    reference_rad: FloatArray,
    safety: SafetyLayer,
    config: LoopConfig | None = None,
    *,
    clock: LoopClock | None = None,
    recorder: Recorder | None = None,
    stop: Flag | None = None,
    estop: Flag | None = None,
    on_sample: Callable[[Sample], None] | None = None,
    on_start: Callable[[float], None] | None = None,
) -> RunReport:
    """Run ``controller`` on ``device`` at a fixed rate for ``len(reference_rad)`` periods.

    Parameters
    ----------
    device : Device
        The exoskeleton (virtual, serial or TCP).
    controller : StatefulController
        Four joints (LH, LK, RH, RK), e.g. a :class:`~imrac.control.PerJoint`; its period must
        be the loop's.  Its optional ``probe(state)`` gives the gains to record and bound.
    reference_rad : ndarray (K, 4)
        Desired joint angles per period, rad.
    safety : SafetyLayer
        Guards four joints; every command passes it.
    config : LoopConfig
        Its ``clock`` picks wall or simulated time (see :class:`LoopConfig`).
    clock : LoopClock, optional
        A clock to use instead (e.g. a test's fake clock): overrides ``config.clock``.
    recorder : Recorder, optional
        Receives every sample and event.
    stop, estop : Flag, optional
        Read once a period, set by a signal handler, another thread (a ``threading.Event``)
        or another process (a :class:`~imrac.runtime.SharedFlag`): ``stop`` ends the run
        normally (motors to zero), ``estop`` latches an emergency stop.
    on_sample : callable, optional
        Called with each :class:`Sample` (live plots).
    on_start : callable, optional
        Called with the wall time (``time.perf_counter``) at ``t = 0``.

    Returns
    -------
    RunReport

    Raises
    ------
    ClockError
        ``config.clock`` is ``device`` and the device sends no TICK, or a simulated device's
        period is not the loop's: raised before any command is sent.
    """
    cfg = config or LoopConfig()
    explicit_clock = clock is not None
    # Start-up waits for a device that may not be there: that is wall time, whatever clock
    # the periods then run on.
    startup = clock if clock is not None else Clock()
    period = 1.0 / cfg.rate_hz
    ref = np.asarray(reference_rad, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != NUM_MOTORS:
        raise ValueError(f"reference must have shape (K, {NUM_MOTORS}), got {ref.shape}")
    if abs(float(controller.dt) - period) > 1e-9 * period + 1e-12:
        raise ValueError(
            f"controller period {controller.dt} s does not match the loop rate {cfg.rate_hz} Hz"
        )
    if safety.n_joints != NUM_MOTORS:
        raise ValueError(f"the safety layer must guard {NUM_MOTORS} joints")
    n_total = ref.shape[0]
    # Statistics in constant memory: a 30-minute session must not grow (1 µs bins to 100 ms).
    tracking = RunningTracking(NUM_MOTORS)
    period_err = RunningPercentiles(resolution=1.0, limit=100_000.0)
    latencies = RunningPercentiles(resolution=1.0, limit=100_000.0)
    missed = 0
    stale = 0
    max_v = 0.0
    final = "completed"
    names, read_gains = _gain_reader(controller)

    def log_events(start: int) -> int:
        for ev in safety.events[start:]:
            if recorder is not None:
                recorder.event(ev.t_s, ev.kind, ev.cause)
        return len(safety.events)

    logged = 0
    # One throw-away step (the state is explicit) compiles the kernels before the device is
    # addressed: a first period spent in the JIT would look like a dead link to the relay.
    warm = controller.initial_state((NUM_MOTORS,))
    controller.step(warm, ref[0], np.zeros(NUM_MOTORS))
    # The full collection before the run (see gc.freeze below) also comes before the device is
    # addressed: on a loaded machine it took more than the relay's 100 ms of allowed silence
    # between the start-up poll and the first command, and the relay dropped the link.
    gc.collect()
    # Start-up: poll until the device answers, motors off.
    t_start = startup.now()
    latest: Measurement | None = None
    try:
        while latest is None:
            device.heartbeat()
            got = device.receive(timeout_s=0.02)
            if got:
                latest = got[-1]
            elif startup.now() - t_start > cfg.startup_timeout_s:
                final = "no_device"
                break
        if latest is not None and not device.simulated and cfg.clock != "wall":
            # A simulated device follows its STATUS with a TICK, in the same write; should it
            # have been read apart, one more poll shows it.  A real device costs this once.
            device.heartbeat()
            got = device.receive(timeout_s=0.1)
            latest = got[-1] if got else latest
    except LinkError as exc:
        final = "no_device"
        safety.fault(0.0, Fault.LINK, str(exc))
    clock_name = "wall"
    if explicit_clock:
        clock_name = "given"
    elif latest is not None and device_clock_serves(device, cfg.clock, cfg.rate_hz):
        clock = DeviceClock(device, pace=cfg.pace)
        clock_name = "device"
    if clock is None:
        clock = startup
    k = 0
    if latest is not None:
        state = controller.initial_state((NUM_MOTORS,))
        last_start = None
        # Before the first command the MCU's watchdog is (rightly) tripped; only a bit that
        # rises later is a fault.
        mcu_seen = latest.status.faults & int(McuFault.WATCHDOG)
        # The MCU's clock, unwrapped (its u32 µs counter wraps every 71.6 min).
        mcu_us = latest.status.t_us
        mcu_s = 0.0
        # Another Python thread (the recorder, a web server) holding the GIL would delay a period
        # by up to the switch interval (5 ms by default): ask for it back within 100 µs.
        switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)
        # A generation-2 collection stalls a period for a millisecond or more: freeze what exists,
        # collect nothing during the run, catch up afterwards.
        gc_was_on = gc.isenabled()
        gc.freeze()
        gc.disable()
        if isinstance(clock, DeviceClock):
            clock.sync()  # every start-up reply in: t = 0 is the device's time now
        t0 = clock.now()
        on_device_time = isinstance(clock, DeviceClock)
        if on_start is not None:
            on_start(time.perf_counter())
        try:
            while k < n_total:
                deadline = t0 + k * period
                clock.sleep_until(deadline)
                start = clock.now()
                if last_start is not None:
                    period_err.add(abs((start - last_start) - period) * 1e6)
                last_start = start
                # On the device's time a period is exactly one period: computed, not
                # differenced (t0 depends on how many start-up polls the device needed).
                t = k * period if on_device_time else start - t0
                if stop is not None and stop.is_set():
                    final = "stopped"
                    break
                if estop is not None and estop.is_set():
                    safety.estop(t, "stop request")
                if recorder is not None and not safety.faults & Fault.RECORDER:
                    lost = recorder.failure
                    if lost is not None:
                        safety.fault(t, Fault.RECORDER, lost)
                got = device.receive()
                if got:
                    latest = got[-1]
                    mcu_s += ((latest.status.t_us - mcu_us) % 2**32) * 1e-6
                    mcu_us = latest.status.t_us
                    for m in got:
                        if m.rtt_s is not None and m.rtt_s >= 0.0:
                            latencies.add(m.rtt_s * 1e6)
                else:
                    stale += 1
                status = latest.status
                # Bits the MCU raises now, not those it reported before.
                new_mcu = status.faults & ~mcu_seen
                mcu_seen = status.faults
                for bit, cause in _MCU_FAULTS:
                    if new_mcu & bit:
                        flag = Fault.ESTOP if bit == McuFault.ESTOP else Fault.MCU
                        safety.fault(t, flag, cause)
                q = latest.angles_rad
                r = ref[k]
                u, state = controller.step(state, r, q)
                gain_vec = read_gains(state)
                if names:
                    safety.check_gains(t, gain_vec, names)
                if got or k == 0:
                    decision = safety.check(t, u, q, measured_at=mcu_s)
                else:
                    # Nothing new this period: hold the last safe output within the link
                    # timeout, fault beyond it.
                    decision = safety.check_timeout(t)
                faulted = safety.faults != Fault.NONE
                v = np.zeros(NUM_MOTORS) if faulted else decision.voltage
                if faulted:
                    device.send_zero()
                else:
                    device.send_voltage(v, enable=True)
                cmd = device.last_command
                assert cmd is not None
                if clock.now() - t0 > (k + 1) * period:
                    missed += 1
                tracking.update(r - q)
                max_v = max(max_v, float(np.max(np.abs(v))))
                sample = Sample(
                    k, t, r, q, np.asarray(u, dtype=float), v, cmd.duty, cmd.direction,
                    gain_vec, int(safety.faults), int(status.faults),
                )  # fmt: skip
                if recorder is not None:
                    recorder.append(sample)
                if on_sample is not None:
                    on_sample(sample)
                logged = log_events(logged)
                k += 1
                if faulted and cfg.stop_on_fault:
                    final = "fault"
                    break
        except LinkError as exc:
            safety.fault(clock.now() - t0, Fault.LINK, str(exc))
            final = "fault"
        finally:
            # Whatever ended the run: zero duty, drivers disabled.
            for _ in range(3):
                try:
                    device.send_zero()
                except LinkError:
                    break
            sys.setswitchinterval(switch)
            gc.unfreeze()
            if gc_was_on:
                gc.enable()
    if final == "completed" and safety.faults != Fault.NONE:
        final = "fault"
    logged = log_events(logged)
    faults = [{"t_s": e.t_s, "cause": e.cause} for e in safety.events if e.kind == "fault"]
    warnings = [{"t_s": e.t_s, "cause": e.cause} for e in safety.events if e.kind == "warning"]
    return RunReport(
        samples=k,
        missed_deadlines=missed,
        period_error_us=_percentiles(period_err),
        latency_us=_percentiles(latencies),
        faults=faults,
        warnings=warnings,
        max_abs_voltage_v=max_v,
        final_state=final,
        clock=clock_name,
        tracking=_tracking(tracking),
        stale_periods=stale,
        rx_errors=device.error_count,
        rate_hz=cfg.rate_hz,
        duration_s=k * period,
        device=device.description,
        gain_names=names,
    )
