"""``imrac run``, ``virtual-device``, ``relay``, ``sessions``, ``export`` (CLI adapters).

Everything that can move a motor is validated before the device is opened: a bad flag
ends with one line and exit status 2 and no frame is ever sent.  A run that ends on a fault
exits with status 3.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
from pathlib import Path
from typing import Any

from .._choices import CONTROLLERS, FAMILY_GAINS
from ..defaults import MAX_AMPLITUDE
from ._common import (
    EXIT_FAULT,
    UsageError,
    existing_db,
    int_arg,
    joint_gains,
    joint_model_args,
    number_arg,
    record_id,
    seed_arg,
    stop_signals,
    with_design,
)

__all__ = ["add_runtime_parsers"]

# 2**24 counts per revolution: beyond any encoder (a 4x-decoded 65,536-line one is 2**18).
MAX_COUNTS_PER_REV = 2**24


# --------------------------------------------------------------------------- imrac run

# The safety settings a command line sets: flag, scale from SI, unit shown.
_SAFETY_FLAGS = {
    "max_speed_rad_s": ("--max-speed", 1.0, "rad/s"),
    "watchdog_s": ("--link-timeout-ms", 1e3, "ms"),
}


def _safety_flag_message(exc: Exception) -> str:
    """A :class:`~imrac.runtime.safety.SafetyError` in the words of the flag that caused it."""
    from ..runtime import SAFETY_RANGES

    text = str(exc)
    for name, (flag, scale, unit) in _SAFETY_FLAGS.items():
        if text.startswith(name):
            lo, hi, _ = SAFETY_RANGES[name]
            return f"{flag} must be in [{lo * scale:g}, {hi * scale:g}] {unit} (a protection)"
    return text


def _build_run(args: argparse.Namespace, *, finish: bool = True) -> dict[str, Any]:
    """Everything the run needs, validated, before any device is opened.

    With ``finish=False`` the controller is left to ``out["finish"]()`` (it may have to be
    designed: seconds of work that must not precede the device's own bad-input check)."""
    from ..experiments import (
        Exercise,
        ExperimentError,
        GaitExperiment,
        controller_spec,
        exercise_references,
        plan_session,
    )
    from ..hw import DeviceSpecError, parse_device_spec
    from ..runtime import SafetyConfig, SafetyError
    from ..trajectories import TrajectoryError

    try:
        kind, opts = parse_device_spec(args.device)
    except DeviceSpecError as exc:
        raise UsageError(str(exc)) from None
    family = str(opts["family"]) if kind == "virtual" else args.family
    if args.family and kind == "virtual" and args.family != family and ":" in args.device:
        raise UsageError(f"--family {args.family} contradicts --device {args.device}")
    family = args.family or family or "amiri2023"  # each one checked where it was read
    dt = 1.0 / args.rate
    duration = args.duration
    if round(duration / dt) < 1:
        raise UsageError("--duration is shorter than one control period")
    if round(duration / dt) > 24 * 3600 * args.rate:
        raise UsageError("--duration longer than 24 h")
    if args.gains is not None and args.controller != "imrac-paper":
        raise UsageError(
            f"--gains sets the initial gains of imrac-paper; {args.controller} has its own "
            "(imrac: its design, --controller-file; imrac-zn: Ziegler-Nichols; mrac: zero)"
        )
    init = None if args.gains is None else joint_gains("--gains", args.gains, family)
    kw: dict[str, Any] = {}
    if not args.plain_mit:
        # On a worn device the MIT rule runs with its robust modifications by default: the
        # plain rule lets Λ drift on the quantised loop until the derivative gain chatters
        # (IMRAC-ZN faults on overspeed after ~38 s at half amplitude; docs/adaptive.md).
        from ..experiments import robust_options

        kw["options"] = robust_options(family)

    models = joint_model_args(args)
    if models:
        kw["models"] = models
    try:
        cfg = GaitExperiment(
            family=family, controllers=(args.controller,), dt=dt, stride_s=args.stride,
            amplitude=args.amplitude, duration_s=duration, initial_gains=init, **kw,
        )  # fmt: skip
    except ExperimentError as exc:
        raise UsageError(str(exc)) from None
    try:
        safety_cfg = SafetyConfig(
            max_speed_rad_s=args.max_speed, watchdog_s=args.link_timeout_ms * 1e-3
        )
    except SafetyError as exc:
        raise UsageError(_safety_flag_message(exc)) from None
    exercise_kw: dict[str, Any] = {}
    if args.trajectory != "gait":
        from ..trajectories import read_trajectory_text

        try:  # read up to its cap, never whole: a huge file is refused in bounded memory
            text = read_trajectory_text(args.trajectory, "--trajectory")
        except TrajectoryError as exc:
            raise UsageError(f"--trajectory must be 'gait' or a CSV file: {exc}") from None
        exercise_kw = {"csv_text": text, "csv_name": Path(args.trajectory).name}
    exercise = Exercise(duration_s=duration, stride_s=args.stride, amplitude=args.amplitude,
                        limits=safety_cfg.limits, **exercise_kw)  # fmt: skip
    if args.record is not None:
        rec = str(args.record)
        if "://" not in rec:
            parent = Path(rec).parent
            if not parent.is_dir():
                raise UsageError(f"--record: directory {parent} does not exist")
            if Path(rec).is_dir():
                raise UsageError(f"--record {rec} is a directory")

    try:
        # The exercise first: a walk outside the range of motion is refused before any
        # design is computed.
        exercise_references(exercise, dt)
    except TrajectoryError as exc:
        raise UsageError(str(exc)) from None
    if args.controller_file is not None:
        if args.controller != "imrac":
            raise UsageError("--controller-file is the designed IMRAC: use --controller imrac")
        # The file is read and checked now, before the device is opened.
        cfg = with_design(cfg, args.controller_file)

    def make_plan() -> dict[str, Any]:
        try:
            spec = controller_spec(with_design(cfg, None), args.controller)
            plan = plan_session(spec, exercise)
        except (ExperimentError, TrajectoryError) as exc:
            raise UsageError(str(exc)) from None
        return {
            "controller": plan.controller, "initial_gains": plan.initial_gains,
            "reference": plan.reference, "trajectory": plan.description, "spec": spec,
        }  # fmt: skip

    out: dict[str, Any] = {"kind": kind, "family": family, "safety": safety_cfg,
                           "models": models, "finish": make_plan}  # fmt: skip
    if finish:
        out.update(make_plan())
    return out


def _check_port_free(spec: str) -> None:
    """A serial device that does not exist or that another run holds is refused now, before
    any work, and without opening it (opening resets an Arduino: the other run would lose
    its device)."""
    from ..hw import parse_device_spec, port_in_use

    kind, opts = parse_device_spec(spec)
    if kind != "serial":
        return
    port = str(opts["port"])
    if not os.path.exists(port):
        raise UsageError(f"--device {spec}: serial port {port} does not exist")
    holder = port_in_use(port)
    if holder is not None:
        raise UsageError(
            f"--device {spec}: serial port {port} is in use by process {holder} (another run?)"
        )


def _check_record(db: str, duration_s: float, rate_hz: float) -> None:
    """``--record``: a file that can be written, on a disk with room for the whole session."""
    from .._outputs import OutputError, check_output_file, free_bytes

    if "://" in db and not db.startswith("sqlite:///"):
        return  # a database server: its own space
    path = db[len("sqlite:///") :] if db.startswith("sqlite:///") else db
    try:
        check_output_file(path, "--record")
    except OutputError as exc:
        raise UsageError(str(exc)) from None
    need = duration_s * rate_hz * RECORD_BYTES_PER_PERIOD + RECORD_MARGIN_BYTES
    free = free_bytes(path)
    if free < need:
        raise UsageError(
            f"--record {path}: {free / 1e6:.1f} MB free on its disk, a {duration_s:g} s session "
            f"at {rate_hz:g} Hz needs about {need / 1e6:.1f} MB"
        )


# What a recorded period takes in SQLite (measured: docs/performance.md), and room for the
# WAL's checkpoints: a session that cannot fit is refused before it starts.
RECORD_BYTES_PER_PERIOD = 400
RECORD_MARGIN_BYTES = 4_000_000


def _cmd_run(args: argparse.Namespace) -> int:
    from ..hw import LinkError, open_device
    from ..metrics import json_value
    from ..runtime import (
        ClockError,
        LoopConfig,
        SafetyLayer,
        enter_realtime,
        gain_names,
        probe_device_clock,
        run_realtime,
    )
    from ..store import SessionRecorder, StoreError

    plan = _build_run(args, finish=False)
    if args.seed is not None and plan["kind"] != "virtual":
        raise UsageError(
            "--seed seeds the in-process virtual device (--device virtual); "
            "imrac virtual-device takes its own --seed"
        )
    if args.record is not None:
        _check_record(str(args.record), args.duration, args.rate)
    _check_port_free(args.device)
    safety = SafetyLayer(4, plan["safety"])
    if args.realtime:
        try:
            enter_realtime()
        except OSError as exc:
            raise UsageError(f"--realtime: cannot switch to SCHED_FIFO: {exc}") from None
    # Everything that takes time comes before the device is opened (the design, the
    # recorder's writer process): a real device's watchdog and link timeout start with it.
    plan.update(plan["finish"]())
    recorder = None
    if args.record is not None:
        meta = {
            "device": args.device,
            "controller": args.controller,
            "family": plan["family"],
            "rate_hz": args.rate,
            "planned_duration_s": args.duration,
            "trajectory": plan["trajectory"],
            "patient_id": args.patient_id,
            "settings": {
                "robust_mit": not args.plain_mit,
                "stride_s": args.stride,
                "amplitude": args.amplitude,
                "initial_gains": plan["initial_gains"],
                "max_speed_rad_s": args.max_speed,
                "link_timeout_ms": args.link_timeout_ms,
            },
        }
        try:
            recorder = SessionRecorder(str(args.record), meta)
        except StoreError as exc:
            raise UsageError(str(exc)) from None
    try:
        # A virtual leg is built from the same (identified) models as the controllers, stepped
        # at the loop's period.
        device = open_device(
            args.device, counts_per_rev=args.counts_per_rev, lockstep=args.clock != "wall",
            rate_hz=args.rate, seed=args.seed or 0, models=plan["models"] or None,
        )  # fmt: skip
    except LinkError as exc:
        if recorder is not None:
            recorder.discard()
        raise UsageError(str(exc)) from None
    try:
        # Whether the clock asked for can run on this device: known before any motion, and
        # the session is then taken back.  Not through the relay unless --clock device asks:
        # a PC that has spoken and then stays silent for 100 ms is dropped by it.
        if plan["kind"] != "tcp" or args.clock == "device":
            probe_device_clock(device, args.clock, args.rate)
    except (ClockError, LinkError) as exc:
        device.close()
        if recorder is not None:
            recorder.discard()
        raise UsageError(str(exc)) from None
    estop = threading.Event()
    with stop_signals(on_usr1=estop.set) as stop:
        # From here on Ctrl-C / SIGTERM stop the motors and SIGUSR1 is an e-stop.
        print(
            f"imrac run: {args.controller} on {device.description} at {args.rate:g} Hz "
            "(Ctrl-C stops, SIGUSR1 is an emergency stop)",
            file=sys.stderr,
            flush=True,
        )
        try:
            if recorder is not None:
                recorder.set_gain_names(gain_names(plan["controller"]))
                recorder.mark_start()
            report = run_realtime(
                device, plan["controller"], plan["reference"], safety,
                LoopConfig(rate_hz=args.rate, clock=args.clock), recorder=recorder, stop=stop,
                estop=estop,
            )  # fmt: skip
        except ClockError as exc:
            if recorder is not None:
                recorder.discard()
            raise UsageError(str(exc)) from None
        finally:
            device.close()
    out = report.to_dict()
    out["controller"] = args.controller
    out["family"] = plan["family"]
    out["initial_gains"] = plan["initial_gains"]
    out["trajectory"] = plan["trajectory"]
    out["robust_mit"] = not args.plain_mit
    lost = None
    if recorder is not None:
        summary = recorder.close(report.final_state, out)
        out["session_id"] = recorder.session_id
        out["record"] = str(args.record)
        out["recording"] = summary.to_dict()
        if summary.error is not None or summary.lost_samples or not summary.outcome_recorded:
            lost = summary
            if report.final_state == "completed":  # the record failed while closing
                out["final_state"] = "fault"
    if args.json:
        print(json.dumps(json_value(out), indent=2))
    else:
        pe = report.period_error_us
        if report.clock == "device":
            print(f"{report.final_state}: {report.samples} periods at {args.rate:g} Hz on "
                  f"{report.device}, on the device's simulated time")  # fmt: skip
        else:
            print(
                f"{report.final_state}: {report.samples} periods at {args.rate:g} Hz on "
                f"{report.device}; period error p50 {pe['p50']:.0f} µs, p99 "
                f"{pe['p99']:.0f} µs, max {pe['max']:.0f} µs; missed deadlines "
                f"{report.missed_deadlines}"
            )
        lat = report.latency_us
        print(f"round trip p50 {lat['p50']:.0f} µs, p99 {lat['p99']:.0f} µs")
        for j in ("hip", "knee"):
            t = report.tracking[j]
            print(f"{j:<5} ME {t['me']:.4f}  AE {t['ae']:.4f}  RMS {t['rms']:.4f} rad")
        for f in report.faults:
            print(f"fault at {f['t_s']:.3f} s: {f['cause']}")
        if recorder is not None and lost is None:
            print(f"recorded session {recorder.session_id} in {args.record}")
    if lost is not None:
        # On stderr as well as in the report: a record with holes is never reported as whole.
        print(
            f"imrac run: {lost.error or 'recording incomplete'}: stored {lost.stored_samples} of "
            f"{lost.sent_samples} periods in session {lost.session_id} of {args.record}"
            + ("" if lost.outcome_recorded else "; its outcome could not be stored"),
            file=sys.stderr,
        )
        return EXIT_FAULT
    return EXIT_FAULT if report.final_state in ("fault", "no_device") else 0


# ------------------------------------------------------------- imrac virtual-device


def _cmd_virtual_device(args: argparse.Namespace) -> int:
    from ..hw import FaultInjection, FirmwareModel, PtyDevice, VirtualExoskeleton, open_pty

    if not args.pty:
        raise UsageError("virtual-device needs --pty (the only transport it serves)")
    try:
        faults = FaultInjection(
            corrupt_prob=args.corrupt, drop_prob=args.drop, delay_s=args.delay_ms * 1e-3,
            glitch_at_s=args.glitch_at, estop_at_s=args.estop_at, vanish_at_s=args.vanish_at,
            mute_at_s=args.mute_at, seed=args.seed,
        )  # fmt: skip
        firmware = FirmwareModel(
            watchdog_s=args.watchdog_ms * 1e-3, counts_per_rev=args.counts_per_rev
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    exo: Any
    if args.firmware is not None:
        exo = _firmware_in_the_loop(args)
    else:
        if args.harness is not None:
            raise UsageError("--harness runs --firmware: give the firmware's ELF too")
        try:
            exo = VirtualExoskeleton(args.family, dt=1.0 / args.rate, firmware=firmware,
                                     seed=args.seed)  # fmt: skip
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    master, slave, path = open_pty()
    server = PtyDevice(exo, master, faults, lockstep=args.clock == "device")
    # SIGUSR1 toggles the virtual MCU's e-stop input.
    with stop_signals(on_usr1=server.estop_toggle.set) as stop:
        print(path, flush=True)
        try:
            ended = server.serve(stop)
        except RuntimeError as exc:  # the emulated MCU's harness died (HarnessError)
            # Its pty closes below: to the host the device has vanished, as a crashed MCU.
            ended = f"failed: {exc}"
        finally:
            for fd in (master, slave):
                try:
                    os.close(fd)
                except OSError:
                    pass
            if args.firmware is not None:
                exo.close()
        print(f"virtual-device: {ended} after {exo.t:.3f} s", file=sys.stderr, flush=True)
        # Unplugged, the process stays until it is told to stop, like the one still running.
        stop.wait()
    return 0


def _firmware_in_the_loop(args: argparse.Namespace) -> Any:
    """``virtual-device --firmware ELF``: the real firmware in simavr, checked before start."""
    from ..hw import CATCH_UP_CYCLES, AvrHarness, FirmwareInTheLoop, HarnessError

    elf = Path(args.firmware)
    if not elf.is_file():
        raise UsageError(f"--firmware {elf} is not a file (build it: make -C firmware)")
    with open(elf, "rb") as f:
        if f.read(4) != b"\x7fELF":
            raise UsageError(f"--firmware {elf} is not an ELF file")
    # What the firmware binary fixes itself cannot be set here: refuse rather than ignore.
    if args.clock != "device":
        raise UsageError("--firmware runs lock-step only (the emulated MCU's own time)")
    if args.watchdog_ms != 50.0:
        raise UsageError(
            "--watchdog-ms is compiled into the firmware (IMRAC_WATCHDOG_US, 50 ms): "
            "rebuild it to change it"
        )
    if args.glitch_at is not None:
        raise UsageError("--glitch-at is the Python model's fault; not with --firmware")
    try:
        harness = AvrHarness(elf, args.harness, min_edge_cycles=CATCH_UP_CYCLES)
        return FirmwareInTheLoop(
            elf, args.family, dt=1.0 / args.rate, seed=args.seed,
            counts_per_rev=args.counts_per_rev, harness=harness,
        )  # fmt: skip
    except (HarnessError, ValueError) as exc:
        raise UsageError(f"--firmware: {exc}") from None


# ------------------------------------------------------------------------ imrac relay


def _cmd_relay(args: argparse.Namespace) -> int:
    # The standard library and pyserial only: the relay runs on a Pi without numpy.
    from ..hw import (
        DeviceSpecError,
        LinkError,
        SerialTransport,
        parse_device_spec,
        parse_host_port,
        run_relay,
    )

    try:
        listen = parse_host_port(args.listen, lowest_port=0)
    except ValueError as exc:
        raise UsageError(f"--listen: {exc}") from None
    try:
        _, opts = parse_device_spec("serial:" + args.serial)
    except DeviceSpecError as exc:
        raise UsageError(str(exc)) from None
    try:
        serial = SerialTransport(str(opts["port"]), int(str(opts["baud"])))
    except LinkError as exc:
        raise UsageError(str(exc)) from None

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    try:
        with stop_signals() as stop:
            stats = run_relay(
                serial, listen, stop, pc_timeout_s=args.pc_timeout_ms * 1e-3, log=log,
                ready=lambda a: print(f"{a[0]}:{a[1]}", flush=True),
            )  # fmt: skip
    except OSError as exc:
        raise UsageError(f"--listen {args.listen}: {exc}") from None
    finally:
        serial.close()
    return 0 if stats.ended == "stopped" else 1


# ------------------------------------------------------------ sessions and export


def _cmd_sessions(args: argparse.Namespace) -> int:
    from ..metrics import json_value
    from ..store import StoreError, list_sessions

    existing_db(args.db)
    try:
        rows = list_sessions(args.db)
    except StoreError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(json_value(rows), indent=2))
        return 0
    print(f"{'id':>4} {'controller':<10} {'device':<24} {'samples':>8}  outcome")
    for r in rows:
        # A session with no outcome was cut off (the process killed, its disk full):
        # "unfinished", in the table and in --json's "outcome".
        print(f"{r['id']:>4} {r['controller']:<10} {r['device'][:24]:<24} {r['samples']:>8}  "
              f"{r['outcome']}")  # fmt: skip
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .._outputs import OutputError, check_output_file
    from ..store import StoreError, export_session

    existing_db(args.db)
    try:
        out = check_output_file(args.out, "--out", (".csv", ".parquet"))
    except OutputError as exc:
        raise UsageError(str(exc)) from None
    try:
        n = export_session(args.db, args.session, out)
    except StoreError as exc:
        raise UsageError(str(exc)) from None
    print(f"wrote {n} samples of session {args.session} to {out}")
    return 0


def add_runtime_parsers(sub: Any) -> None:
    """Register the runtime commands on the ``imrac`` sub-parser collection."""
    r = sub.add_parser("run", help="real-time control of the exoskeleton (virtual or real)")
    r.add_argument("--device", required=True, help="virtual | serial:PORT[@BAUD] | tcp://HOST:PORT")
    r.add_argument("--controller", required=True, type=str.lower, choices=CONTROLLERS)
    r.add_argument(
        "--family",
        choices=list(FAMILY_GAINS),
        help="joint models and adaptive law (default: the device's, else amiri2023)",
    )
    r.add_argument("--rate", type=number_arg("--rate", 0, 10_000), default=1000.0, help="Hz")
    r.add_argument("--duration", type=number_arg("--duration", 0), default=10.0, help="s")
    r.add_argument("--trajectory", default="gait", help="gait | CSV (t_s, hip_deg, knee_deg)")
    r.add_argument("--stride", type=number_arg("--stride", 0), default=2.5, help="stride period, s")
    r.add_argument("--amplitude", type=number_arg("--amplitude", 0, MAX_AMPLITUDE, strict=False),
                   default=0.5, help="share of the normal range of motion")  # fmt: skip
    r.add_argument(
        "--gains",
        help="initial gains of imrac-paper, e.g. hip:K=5.34,Lambda=19.9;knee:K=2.77,Lambda=8.92",
    )
    r.add_argument(
        "--controller-file", help="controller file from imrac design (--controller imrac)"
    )
    r.add_argument("--hip-model", help="hip model instead of the family's: preset, b,a1..a4, file:")
    r.add_argument("--knee-model", help="knee model instead of the family's (as --hip-model)")
    r.add_argument("--counts-per-rev", type=int_arg("--counts-per-rev", 1, MAX_COUNTS_PER_REV),
                   default=8192, help="encoder counts per rev")  # fmt: skip
    r.add_argument("--max-speed", type=number_arg("--max-speed", 0), default=10.0,
                   help="joint speed limit, rad/s")  # fmt: skip
    r.add_argument("--link-timeout-ms", type=number_arg("--link-timeout-ms", 0), default=50.0)
    r.add_argument("--plain-mit", action="store_true",
                   help="the papers' MIT rule without the robust modifications")  # fmt: skip
    r.add_argument("--realtime", action="store_true",
                   help="run the loop under SCHED_FIFO (needs the privilege)")  # fmt: skip
    r.add_argument(
        "--clock",
        choices=["auto", "wall", "device"],
        default="auto",
        help="loop time: device = a simulated device's own time (lock-step), "
        "wall = real time; auto (default): device time if the device is simulated",
    )
    r.add_argument(
        "--seed", type=seed_arg, help="seeds the virtual device's noise (--device virtual)"
    )
    r.add_argument("--record", metavar="DB", help="session store: SQLite path or database URL")
    r.add_argument("--patient-id", type=record_id("--patient-id"),
                   help="patient the session belongs to")  # fmt: skip
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=_cmd_run)

    v = sub.add_parser("virtual-device", help="the virtual exoskeleton behind a pseudo-terminal")
    v.add_argument("--pty", action="store_true", help="serve on a pty; prints its path first")
    v.add_argument("--family", default="amiri2023", choices=list(FAMILY_GAINS))
    # The simulated MCU's watchdog: up to a minute (a test rules the watchdog out with one),
    # never off; the real firmware's is compiled in (50 ms).
    v.add_argument("--watchdog-ms", type=number_arg("--watchdog-ms", 1, 60_000, strict=False),
                   default=50.0)  # fmt: skip
    v.add_argument("--counts-per-rev", type=int_arg("--counts-per-rev", 1, MAX_COUNTS_PER_REV),
                   default=8192)  # fmt: skip
    v.add_argument("--corrupt", type=number_arg("--corrupt", 0, 1, strict=False), default=0.0,
                   help="probability a STATUS frame is corrupted")  # fmt: skip
    v.add_argument("--drop", type=number_arg("--drop", 0, 1, strict=False), default=0.0,
                   help="probability a STATUS frame is lost")  # fmt: skip
    v.add_argument("--delay-ms", type=number_arg("--delay-ms", 0, 1000, strict=False),
                   default=0.0)  # fmt: skip
    v.add_argument("--glitch-at", type=number_arg("--glitch-at", 0, strict=False),
                   help="s: encoder 0 jumps 500 counts")  # fmt: skip
    v.add_argument("--estop-at", type=number_arg("--estop-at", 0, strict=False),
                   help="s: the e-stop input opens")  # fmt: skip
    v.add_argument("--vanish-at", type=number_arg("--vanish-at", 0, strict=False),
                   help="s: the device disappears (pty closed)")  # fmt: skip
    v.add_argument("--mute-at", type=number_arg("--mute-at", 0, strict=False),
                   help="s: the device stops answering")  # fmt: skip
    v.add_argument("--seed", type=seed_arg, default=0, help="seeds the noise and random faults")
    v.add_argument(
        "--clock",
        choices=["device", "wall"],
        default="device",
        help="device (default): lock-step simulated time, one period per host "
        "frame, announced by TICK frames; wall: the leg moves in real time",
    )
    v.add_argument(
        "--rate",
        type=number_arg("--rate", 0, 10_000),
        default=1000.0,
        help="Hz: the period one host frame advances in lock-step (the loop's rate)",
    )
    v.add_argument(
        "--firmware",
        metavar="ELF",
        help="run the real firmware (firmware/build/imrac_exo.elf) in simavr",
    )
    v.add_argument(
        "--harness",
        metavar="PATH",
        help="the imrac_simavr binary (default: next to the ELF, or on PATH)",
    )
    v.set_defaults(func=_cmd_virtual_device)

    y = sub.add_parser("relay", help="Raspberry Pi bridge: Arduino serial <-> PC over TCP")
    y.add_argument("--serial", required=True, help="PORT[@BAUD] of the Arduino")
    y.add_argument("--listen", required=True, help="HOST:PORT for the PC (port 0: any)")
    y.add_argument("--pc-timeout-ms", type=number_arg("--pc-timeout-ms", 1, 1000, strict=False),
                   default=100.0,
                   help="PC silence that counts as a dropped link")  # fmt: skip
    y.set_defaults(func=_cmd_relay)

    s = sub.add_parser("sessions", help="list the recorded sessions of a session store")
    s.add_argument("--db", required=True)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_cmd_sessions)

    e = sub.add_parser("export", help="export one recorded session to CSV or Parquet")
    e.add_argument("--db", required=True)
    e.add_argument("--session", required=True, type=record_id("--session"))
    e.add_argument("--out", required=True, help="FILE.csv or FILE.parquet")
    e.set_defaults(func=_cmd_export)
