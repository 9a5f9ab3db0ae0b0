"""``imrac identify`` and ``imrac excite`` (CLI adapters of :mod:`imrac.identify`)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from .._choices import EXCITATION_SIGNALS, IDENTIFY_METHODS
from .._outputs import atomic_write_text, check_output_file
from ..defaults import SUPPLY_V
from ._common import UsageError, number_arg, record_id, seed_arg, stop_signals

__all__ = ["add_identify_parsers"]

JOINT_INDEX = {"left_hip": 0, "left_knee": 1, "right_hip": 2, "right_knee": 3,
               "hip": 0, "knee": 1}  # fmt: skip
SETTLE_S = 2.0
"""``imrac excite``: time the hold controller gets to bring the other joints to their posture
before the excitation starts (their start-up transient moves the excited joint through the
leg's coupling: a disturbance the model cannot explain).  Not in ``--out``; in the session,
marked by ``settings["lead_in_samples"]``."""


def _load_data(args: argparse.Namespace) -> Any:
    import numpy as np

    from ..identify import IdentificationData, IdentificationError, read_identification_csv

    path = Path(args.data)
    if not path.is_file():
        raise UsageError(f"--data {path} is not a readable file")
    if args.session is not None or path.suffix.lower() in (".db", ".sqlite", ".sqlite3"):
        if args.session is None:
            raise UsageError("--data is a session store: give --session N")
        from ..store import StoreError, load_session

        joint = args.joint or "left_hip"
        if joint not in JOINT_INDEX or joint in ("hip", "knee"):
            raise UsageError(
                "--joint must be left_hip, left_knee, right_hip or right_knee for a session"
            )
        try:
            rec = load_session(str(path), args.session)
        except StoreError as exc:
            # sqlalchemy's messages end in a "(Background on this error ...)" line.
            raise UsageError(str(exc).splitlines()[0]) from None
        cols = rec["columns"]
        rows = rec["rows"]
        if not rows:
            raise UsageError(f"session {args.session} has no samples")
        rate = rec["session"].get("rate_hz")
        try:
            settings = json.loads(rec["session"].get("settings") or "{}")
            lead = int(settings.get("lead_in_samples", 0)) if isinstance(settings, dict) else 0
        except (TypeError, ValueError):
            lead = 0
        ki = cols.index("k")
        rows = [r for r in rows if r[ki] >= lead]
        if not rows:
            raise UsageError(f"session {args.session} has no samples")
        try:
            # Nominal sample times k / rate (as `imrac excite --out` writes them): each voltage
            # is held for one period, which is what the model assumes; the recorded t_s are
            # the loop's start times and carry its jitter (never uniform within 1 %).
            if rate:
                t = [(r[ki] - lead) / float(rate) for r in rows]
            else:
                t = [r[cols.index("t_s")] for r in rows]
            # The voltage the driver applied: the duty sent, after the 8-bit quantisation.
            di, ri = cols.index(f"duty_{joint}"), cols.index(f"direction_{joint}")
            v = [(-1.0 if r[ri] else 1.0) * r[di] / 255.0 * SUPPLY_V for r in rows]
            y = [r[cols.index(f"measured_{joint}_rad")] for r in rows]
        except ValueError:
            raise UsageError("the session lacks voltage or angle columns") from None
        arr = [np.array([np.nan if x is None else x for x in c], dtype=float) for c in (t, v, y)]
        try:
            return IdentificationData(arr[0], arr[1], arr[2])
        except IdentificationError as exc:
            raise UsageError(f"session {args.session}, {joint}: {exc}") from None
    if args.joint is not None:
        raise UsageError("--joint picks a joint of a session store; a CSV has one joint")
    try:
        return read_identification_csv(path)
    except IdentificationError as exc:
        msg = str(exc)  # the parser's own line errors already start with the file name
        if not msg.startswith(path.name):
            msg = f"{path.name}: {msg}"
        raise UsageError(msg) from None


def _check_out(flag: str, value: str | None, suffix: str) -> Path | None:
    """``value`` checked writable by a probe file (:func:`imrac._outputs.check_output_file`)."""
    return None if value is None else check_output_file(value, flag, (suffix,))


def _cmd_identify(args: argparse.Namespace) -> int:
    import numpy as np

    from ..identify import IdentificationError, ModelStructure, identify
    from ..metrics import json_value

    plot = _check_out("--plot", args.plot, ".png")
    save = _check_out("--save", args.save, ".json")
    fix: float | None
    if args.fix_a1.strip().lower() == "free":
        fix = None
    else:
        try:
            fix = float(args.fix_a1)
        except ValueError:
            raise UsageError(
                f"--fix-a1 must be a positive number or 'free', got {args.fix_a1[:40]!r}"
            ) from None
    if not (0.0 <= args.validate < 0.9):
        raise UsageError(f"--validate must be in [0, 0.9), got {args.validate}")
    if args.seed is not None and args.method not in ("ga", "pso", "de"):
        raise UsageError(f"--seed seeds ga, pso and de; --method {args.method} has none")
    try:
        structure = ModelStructure(order=args.order, fix_a1=fix)
        data = _load_data(args)
        result = identify(
            data, structure, method=args.method, validate=args.validate,
            rng=np.random.default_rng(args.seed or 0),
        )  # fmt: skip
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None
    out = result.to_dict()
    out["data"] = str(args.data)
    if save is not None:
        model = {k: out[k] for k in ("b", "a", "order", "fix_a1", "method", "fit_pct", "stable")}
        model["ci95"] = out["ci95"]
        model["dt_s"] = out["dt_s"]
        model["source"] = str(args.data)
        atomic_write_text(save, json.dumps(json_value(model), indent=2) + "\n")
    if plot is not None:
        from ..plotting import close_figure, identification_figure, save_figure

        fig = identification_figure(result)
        save_figure(fig, plot)
        close_figure(fig)
    if args.json:
        print(json.dumps(json_value(out), indent=2))
        return 0
    a = ", ".join(f"{x:.6g}" for x in result.a)
    print(f"{result.method}: b = {result.b:.6g} ± {result.ci95_b:.2g}; a = [{a}]")
    part = "validation" if result.fit_validation_pct is not None else "estimation"
    print(
        f"fit {result.fit_pct:.2f} % ({part}), estimation {result.fit_estimation_pct:.2f} %;"
        f" stable: {result.stable}"
    )
    r = result.residuals
    print(
        f"residuals: {r.whiteness_share_outside:.0%} of lags outside the 99 % whiteness bound, "
        f"{r.xcorr_share_outside:.0%} correlated with the input"
    )
    if save is not None:
        print(f"saved {save} (use it as --plant file:{save})")
    return 0


def _cmd_excite(args: argparse.Namespace) -> int:
    import numpy as np

    from ..hw import JOINTS, DeviceSpecError, LinkError, open_device, parse_device_spec
    from ..identify import ExcitationPlayer, IdentificationError, excitation_signal
    from ..metrics import json_value
    from ..runtime import (
        ClockError,
        LoopConfig,
        SafetyConfig,
        SafetyLayer,
        probe_device_clock,
        run_realtime,
    )

    try:
        parse_device_spec(args.device)
    except DeviceSpecError as exc:
        raise UsageError(str(exc)) from None
    if args.joint not in JOINT_INDEX:
        raise UsageError(f"--joint must be one of {', '.join(JOINT_INDEX)}")
    out = _check_out("--out", args.out, ".csv")
    if out is None and args.record is None:
        raise UsageError("give --out FILE.csv and/or --record DB for the recording")
    if args.record is not None:
        # A SQLite file is probed like any output, before the device is opened; a database
        # server URL is the store's to check.
        rec_path = args.record
        if rec_path.startswith("sqlite:///"):
            rec_path = rec_path[len("sqlite:///") :]
        if "://" not in rec_path:
            check_output_file(rec_path, "--record")
    if abs(args.offset_v or 0.0) + args.amplitude_v > SUPPLY_V:
        raise UsageError(f"--offset-v + --amplitude-v beyond the {SUPPLY_V:g} V supply")
    if args.bit_ms is not None and args.signal != "prbs":
        raise UsageError(f"--bit-ms sets the PRBS bit; --signal {args.signal} has none")
    if args.bit_ms is not None and args.bit_ms * 1e-3 > args.duration:
        raise UsageError(
            f"--bit-ms {args.bit_ms:.4g} is longer than the excitation "
            f"(--duration {args.duration:g})"
        )
    bit_ms = 200.0 if args.bit_ms is None else args.bit_ms
    j = JOINT_INDEX[args.joint]
    dt = 1.0 / args.rate
    offset = args.offset_v
    if offset is None:
        # A knee cannot extend past straight: excite it on the flexion side by default.
        offset = args.amplitude_v if j % 2 == 1 else 0.0
    try:
        u = excitation_signal(
            args.signal, args.amplitude_v, args.duration, dt, np.random.default_rng(args.seed),
            offset_v=offset, bit_s=bit_ms * 1e-3,
        )  # fmt: skip
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None
    lead = round(SETTLE_S / dt)
    u = np.concatenate([np.zeros(lead), u])
    try:
        device = open_device(
            args.device, lockstep=args.clock != "wall", rate_hz=args.rate, seed=args.seed
        )
    except LinkError as exc:
        raise UsageError(str(exc)) from None
    try:
        # Before anything is recorded; not through the relay unless asked (imrac run).
        if not args.device.strip().startswith("tcp://") or args.clock == "device":
            probe_device_clock(device, args.clock, args.rate)
    except (ClockError, LinkError) as exc:
        device.close()
        raise UsageError(str(exc)) from None
    recorder = None
    if args.record is not None:
        from ..store import SessionRecorder, StoreError

        try:
            recorder = SessionRecorder(
                str(args.record),
                {"device": args.device, "controller": f"excite:{args.signal}",
                 "rate_hz": args.rate, "planned_duration_s": u.size * dt,
                 "settings": {"joint": args.joint, "amplitude_v": args.amplitude_v,
                              "offset_v": offset, "seed": args.seed,
                              "lead_in_samples": lead}},
            )  # fmt: skip
        except StoreError as exc:
            device.close()
            raise UsageError(str(exc).splitlines()[0]) from None
    rows: list[tuple[float, float, float]] = []

    def keep(s: Any) -> None:
        # Nominal sample times: each voltage is held for one period, which is what the model
        # assumes; the loop's own start times carry its jitter.
        if s.k >= lead:  # after the hold's settling lead-in
            # The voltage the driver applies: the duty actually sent, not the command before
            # the 8-bit quantisation (0.047 V asked is 0.04706 V applied).
            v = (-1.0 if s.direction[j] else 1.0) * s.duty[j] / 255.0 * device.v_max
            rows.append(((s.k - lead) * dt, v, float(s.measured_rad[j])))

    # The other joints are held at their rest angle by a Ziegler-Nichols PD of the family's
    # models, so they do not swing with the excited one (and out of their range of motion).
    from ..control import PD, PerJoint
    from ..plants import preset_family
    from ..stability import ultimate_gain
    from ..tuning import zn_pd_gains

    family = str(parse_device_spec(args.device)[1].get("family", "amiri2023"))
    models = preset_family(family)
    holds = []
    for name in ("hip", "knee", "hip", "knee"):
        m = models[name]
        ku, tu, _ = ultimate_gain(m.num, m.den)
        g = zn_pd_gains(float(ku), float(tu))
        holds.append(PD(g["K"], g["Lambda"], dt=dt))
    hold = PerJoint(holds)
    # Held posture: hips at 0, knees slightly flexed, clear of the knee's 0 rad stop.
    knee_hold = math.radians(args.knee_hold_deg)
    posture = np.array([0.0, knee_hold, 0.0, knee_hold])

    try:
        with stop_signals() as stop:
            report = run_realtime(
                device, ExcitationPlayer(u, j, 4, dt, hold=hold, closed_loop=args.closed_loop),
                np.tile(posture, (u.size, 1)),
                SafetyLayer(4, SafetyConfig()), LoopConfig(rate_hz=args.rate, clock=args.clock),
                recorder=recorder, stop=stop, on_sample=keep,
            )  # fmt: skip
    except ClockError as exc:
        if recorder is not None:
            recorder.close("no_device", {"error": str(exc)})
        raise UsageError(str(exc)) from None
    finally:
        device.close()
    summary = report.to_dict()
    summary.update(joint=args.joint, signal=args.signal, amplitude_v=args.amplitude_v,
                   offset_v=offset, samples_recorded=len(rows))  # fmt: skip
    if recorder is not None:
        recorder.close(report.final_state, summary)
        summary["session_id"] = recorder.session_id
    if out is not None and rows:
        # The voltage recorded is the one applied: the safety layer may have cut it at a limit.
        # Shortest round-trip digits: the file holds exactly the session's values.
        text = "t_s,voltage_v,angle_rad\n" + "".join(f"{t:.6f},{v!r},{y!r}\n" for t, v, y in rows)
        atomic_write_text(out, text)
        summary["out"] = str(out)
    if args.json:
        print(json.dumps(json_value(summary), indent=2))
    else:
        print(
            f"{report.final_state}: {len(rows)} samples of {args.signal} on {JOINTS[j]} "
            f"({args.amplitude_v:g} V about {offset:g} V)"
            + (f" -> {out}" if out is not None and rows else "")
        )
        for f in report.faults:
            print(f"fault at {f['t_s']:.3f} s: {f['cause']}")
    return 3 if report.final_state in ("fault", "no_device") else 0


def add_identify_parsers(sub: Any) -> None:
    """Register ``identify`` and ``excite``."""
    p = sub.add_parser("identify", help="identify b/(a1 s^3+...+a4) from voltage and angle")
    p.add_argument("--data", required=True, help="CSV (t_s,voltage_v,angle_rad|deg) or session DB")
    p.add_argument("--session", type=record_id("--session"),
                   help="session id when --data is a session store")  # fmt: skip
    p.add_argument("--joint", help="joint of a session (left_hip, ...; default left_hip)")
    p.add_argument("--order", type=int, default=3, help="model order (1..5)")
    p.add_argument("--fix-a1", default="0.001", help="leading coefficient, or 'free'")
    p.add_argument("--method", type=str.lower, choices=list(IDENTIFY_METHODS), default="oe")
    p.add_argument("--validate", type=number_arg("--validate"), default=0.3,
                   help="share held back (at the end)")  # fmt: skip
    p.add_argument("--seed", type=seed_arg, help="ga/pso/de seed (default 0)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--plot", metavar="FILE.png")
    p.add_argument("--save", metavar="model.json", help="save the model (use as file:model.json)")
    p.set_defaults(func=_cmd_identify)

    e = sub.add_parser("excite", help="open-loop voltage excitation through the safety layer")
    e.add_argument("--device", default="virtual", help="virtual | serial:PORT[@BAUD] | tcp://..")
    e.add_argument("--joint", default="left_hip", help="left_hip, left_knee, right_hip, ...")
    e.add_argument("--signal", type=str.lower, choices=list(EXCITATION_SIGNALS), default="prbs")
    e.add_argument("--amplitude-v", type=number_arg("--amplitude-v", 0), default=0.047,
                   help="V (default one 8-bit PWM step)")  # fmt: skip
    e.add_argument("--offset-v", type=number_arg("--offset-v"),
                   help="V (default 0; the knee: the amplitude)")  # fmt: skip
    e.add_argument("--duration", type=number_arg("--duration", 0), default=30.0, help="s")
    e.add_argument("--rate", type=number_arg("--rate", 0, 10_000), default=1000.0, help="Hz")
    e.add_argument("--bit-ms", type=number_arg("--bit-ms", 0),
                   help="PRBS bit, ms (default 200)")  # fmt: skip
    e.add_argument("--closed-loop", action="store_true",
                   help="excite about the hold controller's output (for joints that an open-loop"
                        " excitation drives out of range)")  # fmt: skip
    e.add_argument("--knee-hold-deg", type=number_arg("--knee-hold-deg", 0, 120, strict=False),
                   default=20.0,
                   help="knee angle the hold controller keeps, deg")  # fmt: skip
    e.add_argument("--seed", type=seed_arg, default=0, help="signal (and virtual device) seed")
    e.add_argument(
        "--clock",
        choices=["auto", "wall", "device"],
        default="auto",
        help="loop time (as imrac run --clock)",
    )
    e.add_argument("--out", metavar="FILE.csv", help="t_s,voltage_v,angle_rad for identify")
    e.add_argument("--record", metavar="DB", help="also record the session")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=_cmd_excite)
