"""One live gait-training session: the real-time loop in its own process, its controls (pause,
stop, emergency stop) and a decimated feed of samples for the browser.

The loop runs in a separate process, not a thread of the web server: a server thread
serialising a large response holds the interpreter for milliseconds, and an emergency stop must
reach the motors within one control period whatever the web server is doing.  The controls
are shared events the loop reads every period; the feed and the outcome come back on queues.

Start-up: a freshly spawned process spends seconds (tens of seconds on a loaded machine, more
with numba's cache cold) importing numpy, scipy, numba and the package and compiling the
controller and plant kernels.  So while an application is served (:func:`serve_with_standby`)
one *standby* session process is started ahead of time: it imports everything, runs the loop
for a few periods on a virtual device (every kernel compiled or loaded from the cache) and
waits for the settings of the next session.  :meth:`LiveSession.start` hands the settings to it
(spawning a cold process only if there is no live standby); after the run a new standby is
prepared — not during it, its warm-up would take CPU from the control loop.  A standby exits
when it is dismissed (the application's shutdown, the server's exit) or when its parent dies.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import multiprocessing
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__: list[str] = []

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
    from ..experiments import (
        ControllerSpec,
        Exercise,
        GaitExperiment,
        controller_spec,
        plan_session,
        robust_options,
    )
    from ..plants import JointModel
    from ..runtime import SafetyConfig
    from ..trajectories import RangeOfMotion

    rom = RangeOfMotion.from_deg(hip_deg=tuple(settings["hip_deg"]),
                                 knee_deg=tuple(settings["knee_deg"]))  # fmt: skip
    dt = 1.0 / settings["rate_hz"]
    amp = settings["amplitude_pct"] / 100.0
    design = None
    if settings.get("controller_spec") is not None:
        design = ControllerSpec.from_dict(settings["controller_spec"])
    # The patient's own models (a design made for their body), else the family's.
    models = {
        j: JointModel(float(c[0]), float(c[1]), float(c[2]), float(c[3]), float(c[4]),
                      name=f"body:{j}")
        for j, c in settings.get("models", {}).items()
    }  # fmt: skip
    cfg = GaitExperiment(
        family=settings["family"], controllers=(settings["controller"],), dt=dt,
        stride_s=settings["stride_s"], amplitude=amp, duration_s=settings["duration_s"],
        options=robust_options(settings["family"]), design=design, models=models or None,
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


# The standby's warm-up runs on these settings (the API's defaults on a typical range of
# motion): what matters is what gets imported and compiled, not the numbers.
_WARM_SETTINGS: dict[str, Any] = {
    "patient_id": 0, "controller": "imrac-zn", "speed_class": "Free", "stride_s": 2.5,
    "amplitude_pct": 50.0, "duration_s": 0.5, "strides": None, "device": "virtual",
    "family": "amiri2023", "rate_hz": 1000.0, "hip_deg": [-20.0, 100.0],
    "knee_deg": [-5.0, 120.0],
}  # fmt: skip
_WARM_PERIODS = 30
# The kernels of every controller of the page, the page's default first (a session arriving
# during the warm-up waits for the step under way, not for the rest).  Not "imrac" and "pd":
# their plan *designs* the controller (GA/PSO/DE on simulations, 14-18 s under load: not
# compilation, once per process and walk); their loop runs the kernels warmed here.
_WARM_RUNS = (
    ("imrac-zn", "amiri2023"), ("pid", "amiri2023"), ("mrac", "amiri2023"),
    ("imrac-zn", "amiri2019"),
)  # fmt: skip
_PENDING = object()  # no message on the standby's queue yet


def _warm_imports() -> None:
    for name in ("..hw.device", "..runtime.loop", "..runtime.safety", "..store"):
        importlib.import_module(name, __package__)


def _warm_run(controller: str, family: str) -> None:
    """Build a plan and run the loop for a few periods on a virtual device without a recorder:
    numba compiles (or loads from its cache) every kernel such a session runs."""
    from ..hw import open_device
    from ..runtime import LoopConfig, SafetyLayer, run_realtime

    settings = {**_WARM_SETTINGS, "controller": controller, "family": family}
    plan = build_plan(settings)
    device = open_device(settings["device"], rate_hz=settings["rate_hz"])
    try:
        run_realtime(
            device, Pausable(plan["controller"], threading.Event()),
            plan["reference"][:_WARM_PERIODS], SafetyLayer(4, plan["safety"]),
            LoopConfig(rate_hz=settings["rate_hz"]), on_sample=lambda _s: None,
        )  # fmt: skip
    finally:
        device.close()


def _warm_up(jobs: Any, *, strict: bool = False) -> Any:
    """The standby's warm-up, step by step; stops early when a message arrives on ``jobs``
    (returned; :data:`_PENDING` if none).  A failing step is reported on stderr and skipped
    (``strict``: raised) — the session then compiles what it needs itself, only later."""
    steps: list[tuple[str, Any]] = [("imports", _warm_imports)]
    steps += [(f"{c} {f}", lambda c=c, f=f: _warm_run(c, f)) for c, f in _WARM_RUNS]
    for name, step in steps:
        try:
            return jobs.get_nowait()
        except queue.Empty:
            pass
        try:
            step()
        except Exception as exc:
            if strict:
                raise
            print(f"imrac: session warm-up ({name}) failed: {type(exc).__name__}: {exc}",
                  file=sys.stderr)  # fmt: skip
    return _PENDING


def _session_main(
    stop: Any, estop: Any, paused: Any, feed: Any, done: Any, jobs: Any, ready: Any,
    warm: bool,
) -> None:  # fmt: skip
    """A session process: (if ``warm``) warm up, then wait for ``(settings, db)`` on ``jobs``
    and run that one session; ``None`` on ``jobs`` dismisses it."""
    parent = multiprocessing.parent_process()
    lock = threading.Lock()
    in_session = [False]

    def watch_parent() -> None:
        # If the web server dies, nobody can press stop any more: stop the motors.  A standby
        # (no session yet: nothing open) just goes.
        while parent is not None and parent.is_alive():
            time.sleep(0.05)
        estop.set()
        with lock:
            if not in_session[0]:
                os._exit(0)

    threading.Thread(target=watch_parent, daemon=True).start()
    # Ctrl-C in the server's terminal reaches its whole process group: a standby leaves its
    # dismissal to the server.
    interrupt = signal.signal(signal.SIGINT, signal.SIG_IGN)
    writer = None
    if warm:
        # The recorder's writer process too, started now (its interpreter's start-up would
        # otherwise be most of the session's); it waits for the session it records.
        from ..store import SessionWriter

        writer = SessionWriter()
    msg: Any = _warm_up(jobs) if warm else _PENDING
    ready.set()
    while msg is _PENDING:
        try:
            msg = jobs.get(timeout=0.1)
        except queue.Empty:
            pass
    if msg is None:
        if writer is not None:
            writer.dismiss()
        return
    with lock:
        in_session[0] = True
    signal.signal(signal.SIGINT, interrupt)
    settings, db = msg
    try:
        _run_session(settings, db, stop, estop, paused, feed, done, writer)
    finally:
        if writer is not None:
            writer.dismiss()  # if the session did not take it


def _run_session(
    settings: dict[str, Any], db: str, stop: Any, estop: Any, paused: Any,
    feed: Any, done: Any, writer: Any = None,
) -> None:  # fmt: skip
    """One session: build, open the device, record, run; report back on ``done``."""
    from ..hw import open_device
    from ..runtime import (
        LoopConfig,
        SafetyLayer,
        enter_realtime,
        gain_names,
        realtime_when,
        run_realtime,
    )  # fmt: skip
    from ..store import SessionRecorder

    try:
        plan = build_plan(settings)
        # The recorder before the device: a real device's watchdog and link timeout start
        # when it is opened, so everything slow comes first.
        recorder = SessionRecorder(db, {
            "device": settings["device"], "controller": settings["controller"],
            "family": settings["family"], "rate_hz": settings["rate_hz"],
            "planned_duration_s": settings["duration_s"], "trajectory": plan["description"],
            "patient_id": settings["patient_id"],
            "settings": {**settings, "initial_gains": plan["initial_gains"]},
        }, writer=writer)  # fmt: skip
    except Exception as exc:
        done.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    try:
        device = open_device(settings["device"], rate_hz=settings["rate_hz"])
    except Exception as exc:
        recorder.discard()  # nothing moved: no session to show
        done.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    done.put(("started", recorder.session_id))
    recorder.set_gain_names(gain_names(plan["controller"]))
    recorder.mark_start()
    stride = settings["stride_s"]
    duration = settings["duration_s"]
    # The feed is decimated on the wall clock, not the session's time: a simulated session
    # that runs behind the wall under load still gives the page 25 entries a second (each
    # the latest period), and every faulted period is sent.
    last = [-1.0]
    t0 = [float("nan")]  # the loop's t = 0 on the monotonic clock (perf_counter: the same here)
    # How the loop was scheduled, kept in the session's report (not a silent fallback): its
    # class, and whether an e-stop would have raised it to real time.
    scheduling: dict[str, Any] = {"loop": "ordinary", "realtime_on_estop": False}

    def on_start(t: float) -> None:
        t0[0] = t
        # The loop's scheduling class (imrac.runtime.priority), chosen here: the device has
        # answered (a simulated one has sent its TICK) and the plan is built (an "imrac" plan
        # designs its controller first: seconds of computing that must not be real-time).
        # A real device's periods are the hardware's: the loop is real-time where the system
        # allows it (root or CAP_SYS_NICE).  A simulated device's loop runs on its own time,
        # exact whatever the wall does, and stays ordinary: real-time, its 47-65 % of a core
        # left the browser beside it unscheduled for up to 3.2 s (docs/performance.md, "The
        # live view's freezes").  The e-stop's watcher (below) raises it when the e-stop comes.
        if not device.simulated:
            with contextlib.suppress(OSError):
                enter_realtime()
                scheduling["loop"] = "real-time"

    def on_sample(s: Any) -> None:
        now = time.perf_counter()
        if now - last[0] < FEED_PERIOD_S and s.faults == 0:
            return
        last[0] = now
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
                # When this period's command went out (wall clock: the e-stop's latency is
                # measured from the click to the first zero command).
                "epoch": round(time.time(), 4),
            })  # fmt: skip
        except queue.Full:
            pass  # the browser is behind: drop, never block the loop

    try:
        # Real-time within 2 ms of an e-stop, whatever the loop's class; back after the run.
        with realtime_when(estop) as watched:
            scheduling["realtime_on_estop"] = watched
            rep = run_realtime(
                device, Pausable(plan["controller"], paused), plan["reference"],
                # A simulated device runs on its own time, paced to the wall clock for the live
                # display: under load the session runs slower than real time, never faults.
                SafetyLayer(4, plan["safety"]),
                LoopConfig(rate_hz=settings["rate_hz"], pace=1.0), recorder=recorder,
                stop=stop, estop=estop, on_sample=on_sample, on_start=on_start,
            )  # fmt: skip
        out = {**rep.to_dict(), "scheduling": scheduling}
        summary = recorder.close(rep.final_state, out)
        faults = out["faults"]
        if summary.error is not None and not any(
            f["cause"] == summary.error for f in faults
        ):  # the record failed while closing: the clinician is told
            faults = [*faults, {"t_s": None, "cause": summary.error}]
        final = rep.final_state if summary.error is None else "fault"
        done.put(("done", {"final_state": final, "faults": faults,
                           "recording": summary.to_dict()}))  # fmt: skip
    except Exception as exc:  # the loop zeroes the motors itself; report the cause
        recorder.close("error", {"error": str(exc)})
        done.put(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        device.close()


class _Worker:
    """A session process with its controls, feed and queues (made together: a multiprocessing
    event or queue reaches a child only when the child is started)."""

    def __init__(self, warm: bool) -> None:
        from ..runtime import SharedFlag

        ctx = multiprocessing.get_context("spawn")
        # Lock-free flags, not multiprocessing events: the loop reads all three every period,
        # and an e-stop must never wait for a lock the loop holds (imrac.runtime.flag).
        self.events: dict[str, Any] = {k: SharedFlag(ctx) for k in ("stop", "estop", "paused")}
        self.feed: Any = ctx.Queue(maxsize=5000)
        self.done: Any = ctx.Queue()
        self.jobs: Any = ctx.Queue()
        self.ready: Any = ctx.Event()  # set when the warm-up is over
        self.proc: Any = ctx.Process(
            target=_session_main,
            args=(self.events["stop"], self.events["estop"], self.events["paused"], self.feed,
                  self.done, self.jobs, self.ready, warm),
            name="imrac-session",  # not a daemon: it starts the recorder's writer process
        )  # fmt: skip
        self.proc.start()

    def dismiss(self, grace_s: float = 0.5) -> None:
        """End a process that has not been given a session (no device, no record open)."""
        if self.proc.is_alive():
            self.jobs.put(None)  # read between warm-up steps and while waiting
            self.proc.join(grace_s)
        if self.proc.is_alive():
            self.proc.terminate()  # mid warm-up step
            self.proc.join(5.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(5.0)


class _Standby:
    """At most one warm session process per server process, kept while an app is served."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._served = 0  # applications in their lifespan
        self._worker: _Worker | None = None
        self._exit_hook = False

    @property
    def process(self) -> Any:
        """The standby's process, or None."""
        return None if self._worker is None else self._worker.proc

    def open(self) -> None:
        """An application starts being served: prepare a standby."""
        with self._lock:
            self._served += 1
            self._prepare()

    def close(self) -> None:
        """An application stops being served; the last one dismisses the standby."""
        with self._lock:
            self._served = max(0, self._served - 1)
            worker = self._worker if self._served == 0 else None
            if worker is not None:
                self._worker = None
        if worker is not None:
            worker.dismiss()

    def shutdown(self) -> None:
        """At the interpreter's exit (multiprocessing would otherwise wait for the standby)."""
        with self._lock:
            self._served = 0
            worker, self._worker = self._worker, None
        if worker is not None:
            worker.dismiss()

    def replenish(self) -> None:
        """After a session: prepare the next one's process (while an app is served)."""
        with self._lock:
            self._prepare()

    def take(self) -> _Worker | None:
        """The standby for a session (alive, warm or still warming up), or None."""
        with self._lock:
            worker, self._worker = self._worker, None
        if worker is not None and not worker.proc.is_alive():
            worker.dismiss()
            return None
        return worker

    def _prepare(self) -> None:
        if self._served > 0 and self._worker is None:
            self._worker = _Worker(warm=True)
            if not self._exit_hook:
                # Registered after multiprocessing's own exit handler (imported by the start
                # above), so it runs first: that handler joins non-daemon children.
                atexit.register(self.shutdown)
                self._exit_hook = True


_STANDBY = _Standby()


def serve_with_standby(app: Any) -> None:
    """Keep a warm session process while ``app`` (a FastAPI/Starlette application) is served:
    prepared when its lifespan starts, dismissed when it ends."""
    inner = app.router.lifespan_context

    @contextlib.asynccontextmanager
    async def lifespan(a: Any) -> AsyncIterator[Any]:
        _STANDBY.open()
        try:
            async with inner(a) as state:
                yield state
        finally:
            _STANDBY.close()

    app.router.lifespan_context = lifespan


@dataclass
class LiveSession:
    """A run in progress (or finished), seen from the web server."""

    patient_id: int
    session_id: int = -1
    report: dict[str, Any] | None = None
    error: str | None = None
    estop_requested_t: float | None = None
    loop_t0_monotonic: float | None = None
    startup_s: float | None = None  # from start() to the process's "started"
    standby: str = "none"  # the process it ran in: "ready", "warming" (a standby) or "none"
    feed: deque[dict[str, Any]] = field(default_factory=lambda: deque(maxlen=2000))
    estop_by: str = ""
    estop_requested_epoch: float | None = None
    estop_state: str | None = None  # the state the e-stop found the session in
    fault_epoch: float | None = None  # the first zero command for a fault (the e-stop's too)
    last_t_s: float | None = None
    summary: dict[str, Any] | None = None  # set by the web app once the session has ended
    _requested: set[str] = field(default_factory=set)  # "stop", "estop": pending or sent
    _db: str | None = None
    _seq: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _proc: Any = None
    _events: dict[str, Any] = field(default_factory=dict)
    _ended: threading.Event = field(default_factory=threading.Event)
    _news: threading.Condition = field(default_factory=threading.Condition)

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
        """Hand the settings to the standby process (or spawn one); return once it has opened
        the device and the record."""
        t_begin = time.monotonic()
        self._db = db
        worker = _STANDBY.take()
        if worker is None:
            worker = _Worker(warm=False)
        else:
            self.standby = "ready" if worker.ready.is_set() else "warming"
        with self._lock:
            self._proc, self._events = worker.proc, worker.events
            # A stop or e-stop asked while this session was being handed over: its loop sees
            # it at its first period (the command there is zero), and the record keeps it.
            for name in self._requested:
                self._events[name].set()
        worker.jobs.put((settings, db))
        kind, value = self._wait_started(worker.done, t_begin + timeout_s)
        self.startup_s = round(time.monotonic() - t_begin, 3)
        if kind != "started":
            self._ended.set()
            _STANDBY.replenish()
            raise RuntimeError(str(value))
        self.session_id = int(value)
        threading.Thread(target=self._drain, args=(worker.feed, worker.done), daemon=True).start()

    def abandon(self) -> None:
        """A start refused before it was handed over (its settings): it never ran."""
        self.error = self.error or "refused"
        self._ended.set()
        with self._news:
            self._news.notify_all()

    def _wait_started(self, done: Any, deadline: float) -> tuple[str, Any]:
        while True:
            try:
                kind, value = done.get(timeout=0.1)
                return str(kind), value
            except queue.Empty:
                pass
            if not self._proc.is_alive():
                try:  # what it said last may still be in the pipe
                    kind, value = done.get(timeout=0.5)
                    return str(kind), value
                except queue.Empty:
                    return "error", "the session process ended before it started"
            if time.monotonic() > deadline:
                self._proc.kill()
                self._proc.join(5.0)
                return "error", "the session process did not start"

    def _drain(self, feed: Any, done: Any) -> None:
        try:
            self._follow(feed, done)
            self._audit()
        finally:
            # The run is over: prepare the next session's process now, not during the run (its
            # warm-up would take CPU from the control loop).
            _STANDBY.replenish()
            self._ended.set()
            with self._news:
                self._news.notify_all()

    def _follow(self, feed: Any, done: Any) -> None:
        while True:
            try:
                x = feed.get(timeout=0.05)
            except queue.Empty:
                x = None
            if x is not None:
                self._take(x)
                continue
            try:
                kind, value = done.get_nowait()
            except queue.Empty:
                if not self._proc.is_alive():
                    self.error = self.error or "the session process ended unexpectedly"
                    return
                continue
            # The feed's last samples may still be in flight behind the outcome.
            while True:
                try:
                    x = feed.get(timeout=0.1)
                except queue.Empty:
                    break
                self._take(x)
            if kind == "done":
                self.report = value
            else:
                self.error = str(value)
            self._proc.join(timeout=10)
            return

    def _take(self, x: dict[str, Any]) -> None:
        """One feed entry from the session process, numbered: ``seq`` is the browsers' cursor."""
        if self.loop_t0_monotonic is None:
            self.loop_t0_monotonic = x["t0_monotonic"]
        x.pop("t0_monotonic", None)
        if x.get("faults") and self.fault_epoch is None:
            self.fault_epoch = x.get("epoch")
        with self._lock:
            self._seq += 1
            x["seq"] = self._seq
            self.feed.append(x)
            self.last_t_s = x.get("t_s")
        with self._news:
            self._news.notify_all()

    def wait_news(self, seq: int, timeout: float) -> None:
        """Return when the feed has an entry after ``seq``, the session has ended, or after
        ``timeout`` s (the live stream sends each entry as it comes, not on a timer)."""
        with self._news:
            self._news.wait_for(lambda: self._seq > seq or self._ended.is_set(), timeout)

    def estop_info(self) -> dict[str, Any] | None:
        """The e-stop, if one was asked for: when (wall-clock epoch), by whom, in which state,
        and when the loop commanded zero duty (``acted_epoch``; None until it has)."""
        if self.estop_requested_epoch is None:
            return None
        return {"requested_epoch": self.estop_requested_epoch, "acted_epoch": self.fault_epoch,
                "by": self.estop_by, "state": self.estop_state}  # fmt: skip

    def _audit(self) -> None:
        """Who asked for the emergency stop, in the session's record (the loop recorded when
        it acted)."""
        if self.estop_requested_t is None or self.session_id < 0 or self._db is None:
            return
        from ..store import StoreError, append_event

        t = (None if self.loop_t0_monotonic is None
             else max(0.0, self.estop_requested_t - self.loop_t0_monotonic))  # fmt: skip
        with contextlib.suppress(StoreError):  # the record's own failure is reported already
            append_event(self._db, self.session_id, t, "audit",
                         f"emergency stop requested by {self.estop_by or 'unknown'}")  # fmt: skip

    def stop(self) -> None:
        """End the run normally (motors to zero); while starting, it ends at its first period."""
        with self._lock:
            self._requested.add("stop")
            if self._events:
                self._events["stop"].set()

    def emergency_stop(self, by: str = "") -> None:
        """Latch the safe state at the next control period, in any state: a session still
        starting gets it before its first period (nothing moves), never a previous session."""
        state = self.state
        with self._lock:
            if self.estop_requested_t is None:
                self.estop_requested_t = time.monotonic()
                self.estop_requested_epoch = time.time()
                self.estop_by = by
                self.estop_state = state
            self._requested.add("estop")
            if self._events:
                self._events["estop"].set()

    @property
    def state(self) -> str:
        """``starting`` → ``running`` ⇄ ``paused`` → ``stopping`` → ``ended`` (the one state
        the page shows; :attr:`outcome` says how it ended)."""
        if self._ended.is_set():
            return "ended"
        if self.session_id < 0:
            return "starting"
        if self._requested:
            return "stopping"
        if self._events and self._events["paused"].is_set():
            return "paused"
        return "running"

    @property
    def outcome(self) -> str | None:
        """How an ended session ended: ``completed``, ``stopped``, ``estop``, ``fault`` or
        ``error`` (it never ran); None before it ends."""
        if not self._ended.is_set():
            return None
        if self.report is None:
            return "error"
        if self.estop_requested_t is not None:
            return "estop"
        return str(self.report.get("final_state"))

    def wait(self, timeout: float | None = None) -> bool:
        """Wait for the outcome."""
        return self._ended.wait(timeout)
