"""One live gait-training session: the real-time loop in its own process, its controls (pause,
stop, emergency stop) and a decimated feed of samples for the browser.

The loop runs in a separate process, not a thread of the web server: a server thread
serialising a large response holds the interpreter for milliseconds, and an emergency stop must
reach the motors within one control period whatever the web server is doing.  The controls
are shared events the loop reads every period; the feed and the outcome come back on queues.
"""

from __future__ import annotations

import multiprocessing
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["LiveSession", "Pausable", "build_plan"]

FEED_PERIOD_S = 0.04  # 25 Hz to the browser


class Pausable:
    """Wraps a controller: while ``paused`` is set it commands 0 V and the walk holds still."""

    def __init__(self, inner: Any, paused: Any) -> None:
        self.inner = inner
        self.paused = paused
        self.dt = inner.dt
        self.controllers = getattr(inner, "controllers", None)

    def initial_state(self, shape: tuple[int, ...]) -> Any:
        return self.inner.initial_state(shape)

    def step(self, state: Any, reference: Any, measurement: Any) -> tuple[Any, Any]:
        if self.paused.is_set():
            return np.zeros(np.shape(measurement)), state
        u, new = self.inner.step(state, reference, measurement)
        return u, new


def build_plan(settings: dict[str, Any]) -> dict[str, Any]:
    """Reference, controller and safety limits for validated session ``settings``: the one
    session plan (:func:`imrac.experiments.plan_session`) from the controller's spec —
    ``settings["controller_spec"]`` (a controller file's content, e.g. a patient's design)
    when given, else the named controller for the family.

    Raises ``TrajectoryError`` when the walk would leave the patient's range of motion and
    ``ExperimentError``/``SpecError`` for unusable controller settings — before anything moves.
    """
    from ..adaptive import AdaptiveOptions
    from ..experiments import (
        ControllerSpec,
        Exercise,
        GaitExperiment,
        controller_spec,
        plan_session,
    )
    from ..runtime.safety import SafetyConfig
    from ..trajectories import RangeOfMotion
    from ..tuning import default_bounds

    rom = RangeOfMotion.from_deg(hip_deg=tuple(settings["hip_deg"]),
                                 knee_deg=tuple(settings["knee_deg"]))  # fmt: skip
    dt = 1.0 / settings["rate_hz"]
    amp = settings["amplitude_pct"] / 100.0
    box = default_bounds("pd" if settings["family"] == "amiri2023" else "pid")
    design = None
    if settings.get("controller_spec") is not None:
        design = ControllerSpec.from_dict(settings["controller_spec"])
    cfg = GaitExperiment(
        family=settings["family"], controllers=(settings["controller"],), dt=dt,
        stride_s=settings["stride_s"], amplitude=amp, duration_s=settings["duration_s"],
        options=AdaptiveOptions.robust(box.lower, box.upper), design=design,
    )  # fmt: skip
    spec = controller_spec(cfg, settings["controller"])
    plan = plan_session(spec, Exercise(
        duration_s=settings["duration_s"], stride_s=settings["stride_s"], amplitude=amp,
        speed_class=settings["speed_class"], limits=rom,
    ))  # fmt: skip
    return {
        "reference": plan.reference,
        "controller": plan.controller,
        "safety": SafetyConfig(limits=rom),
        "initial_gains": plan.initial_gains,
        "description": plan.description,
    }


def _session_main(
    settings: dict[str, Any], db: str, stop: Any, estop: Any, paused: Any,
    feed: Any, done: Any,
) -> None:  # fmt: skip
    """The loop process: build, open the device, record, run; report back on ``done``."""
    from ..hw.device import open_device
    from ..runtime.loop import LoopConfig, gain_names, run_realtime
    from ..runtime.safety import SafetyLayer
    from ..store import SessionRecorder

    parent = multiprocessing.parent_process()

    def watch_parent() -> None:
        # If the web server dies, nobody can press stop any more: stop the motors.
        while parent is not None and parent.is_alive():
            time.sleep(0.05)
        estop.set()

    threading.Thread(target=watch_parent, daemon=True).start()
    try:
        plan = build_plan(settings)
        device = open_device(settings["device"])
    except Exception as exc:
        done.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    recorder = SessionRecorder(db, {
        "device": settings["device"], "controller": settings["controller"],
        "family": settings["family"], "rate_hz": settings["rate_hz"],
        "planned_duration_s": settings["duration_s"], "trajectory": plan["description"],
        "patient_id": settings["patient_id"],
        "settings": {**settings, "initial_gains": plan["initial_gains"]},
    })  # fmt: skip
    done.put(("started", recorder.session_id))
    recorder.set_gain_names(gain_names(plan["controller"]))
    recorder.mark_start()
    stride = settings["stride_s"]
    duration = settings["duration_s"]
    last = [-1.0]
    t0 = [float("nan")]  # the loop's t = 0 on the monotonic clock (perf_counter: the same here)

    def on_start(t: float) -> None:
        t0[0] = t

    def on_sample(s: Any) -> None:
        if s.t_s - last[0] < FEED_PERIOD_S and s.faults == 0:
            return
        last[0] = s.t_s
        try:
            feed.put_nowait({
                "t_s": round(s.t_s, 4), "t0_monotonic": t0[0],
                "desired_rad": np.round(s.desired_rad, 5).tolist(),
                "measured_rad": np.round(s.measured_rad, 5).tolist(),
                "voltage_v": np.round(s.voltage_v, 4).tolist(),
                "gains": np.round(s.gains, 5).tolist(), "faults": int(s.faults),
                "strides": int(s.t_s // stride),
                "time_left_s": round(max(0.0, duration - s.t_s), 2),
                "paused": paused.is_set(),
            })  # fmt: skip
        except queue.Full:
            pass  # the browser is behind: drop, never block the loop

    try:
        rep = run_realtime(
            device, Pausable(plan["controller"], paused), plan["reference"],
            SafetyLayer(4, plan["safety"]), LoopConfig(rate_hz=settings["rate_hz"]),
            recorder=recorder, stop=stop, estop=estop, on_sample=on_sample, on_start=on_start,
        )  # fmt: skip
        out = rep.to_dict()
        recorder.close(rep.final_state, out)
        done.put(("done", {"final_state": rep.final_state, "faults": out["faults"]}))
    except Exception as exc:  # the loop zeroes the motors itself; report the cause
        recorder.close("error", {"error": str(exc)})
        done.put(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        device.close()


@dataclass
class LiveSession:
    """A run in progress (or finished), seen from the web server."""

    patient_id: int
    session_id: int = -1
    report: dict[str, Any] | None = None
    error: str | None = None
    estop_requested_t: float | None = None
    loop_t0_monotonic: float | None = None
    feed: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=2000))
    _seq: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _proc: Any = None
    _events: dict[str, Any] = field(default_factory=dict)
    _ended: threading.Event = field(default_factory=threading.Event)

    @property
    def running(self) -> bool:
        """True until the loop process has reported its outcome."""
        return not self._ended.is_set()

    @property
    def paused(self) -> Any:
        """The pause event."""
        return self._events["paused"]

    def since(self, seq: int) -> list[dict[str, Any]]:
        """Feed entries after ``seq``."""
        with self._lock:
            return [x for x in self.feed if x["seq"] > seq]

    def start(self, settings: dict[str, Any], db: str, timeout_s: float = 60.0) -> None:
        """Spawn the loop process; return once it has opened the device and the record."""
        ctx = multiprocessing.get_context("spawn")
        self._events = {k: ctx.Event() for k in ("stop", "estop", "paused")}
        feed: Any = ctx.Queue(maxsize=5000)
        done: Any = ctx.Queue()
        self._proc = ctx.Process(
            target=_session_main,
            args=(settings, db, self._events["stop"], self._events["estop"],
                  self._events["paused"], feed, done),
            name="imrac-session",  # not a daemon: it starts the recorder's writer process
        )  # fmt: skip
        self._proc.start()
        try:
            kind, value = done.get(timeout=timeout_s)
        except queue.Empty:
            self._proc.kill()
            raise RuntimeError("the session process did not start") from None
        if kind != "started":
            self._ended.set()
            raise RuntimeError(str(value))
        self.session_id = int(value)
        threading.Thread(target=self._drain, args=(feed, done), daemon=True).start()

    def _drain(self, feed: Any, done: Any) -> None:
        while True:
            try:
                x = feed.get(timeout=0.05)
            except queue.Empty:
                x = None
            if x is not None:
                if self.loop_t0_monotonic is None:
                    self.loop_t0_monotonic = x["t0_monotonic"]
                x.pop("t0_monotonic", None)
                with self._lock:
                    self._seq += 1
                    x["seq"] = self._seq
                    self.feed.append(x)
                continue
            try:
                kind, value = done.get_nowait()
            except queue.Empty:
                if not self._proc.is_alive():
                    self.error = self.error or "the session process ended unexpectedly"
                    self._ended.set()
                    return
                continue
            # The feed's last samples may still be in flight behind the outcome.
            while True:
                try:
                    x = feed.get(timeout=0.1)
                except queue.Empty:
                    break
                x.pop("t0_monotonic", None)
                with self._lock:
                    self._seq += 1
                    x["seq"] = self._seq
                    self.feed.append(x)
            if kind == "done":
                self.report = value
            else:
                self.error = str(value)
            self._proc.join(timeout=10)
            self._ended.set()
            return

    def stop(self) -> None:
        """End the run normally (motors to zero)."""
        self._events["stop"].set()

    def emergency_stop(self) -> None:
        """Latch the safe state at the next control period."""
        self.estop_requested_t = time.monotonic()
        self._events["estop"].set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the outcome."""
        return self._ended.wait(timeout)
