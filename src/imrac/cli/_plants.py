"""``imrac plants``, ``step``, ``tune`` and ``demo``: the joint models, their step responses
and tuning (CLI adapter)."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .._choices import CONTROLLER_GAINS, CRITERIA, METHODS
from .._outputs import check_output_dir, check_output_file
from ..defaults import SUPPLY_V
from ._common import UsageError, number_arg, parse_plant, seed_arg, shown

if TYPE_CHECKING:
    from ..plants import ActuatorChain, SensorChain
    from ..sim import StepResponse
    from ..tuning import Bounds

__all__ = ["add_demo_parser", "add_plant_parsers", "parse_bounds"]


def _poles_list(resp: StepResponse, i: int) -> list[list[float]]:
    import numpy as np

    # NaN marks a root cancelled between numerator and denominator (not a pole).
    return [[float(p.real), float(p.imag)] for p in resp.poles[i] if np.isfinite(p)]


def _step_record(resp: StepResponse, i: int = 0) -> dict[str, Any]:
    info = resp.info().to_dict(i)
    rec: dict[str, Any] = dict(info)
    rec["poles"] = _poles_list(resp, i)
    rec["pole_plane"] = "s" if resp.view == "continuous" else "z"
    # Margins and Routh-Hurwitz of the ideal continuous loop C G (both views).
    rec["margins"] = resp.margins().to_dict(i)
    routh = resp.routh(i)
    rec["routh_hurwitz"] = {"stable": bool(routh.stable), "sign_changes": int(routh.sign_changes)}
    return rec


def _cmd_plants(args: argparse.Namespace) -> int:
    from ..metrics import json_value
    from ..plants import PRESET_SOURCES, PRESETS

    records = []
    for name, model in PRESETS.items():
        d = model.to_dict()
        d["source"] = PRESET_SOURCES[name]
        records.append(d)
    if args.json:
        print(json.dumps(json_value(records), indent=2))
        return 0
    print(f"{'preset':<16} {'transfer function (V -> rad)':<58} {'DC gain':>9}  poles [rad/s]")
    for name, model in PRESETS.items():
        poles = ", ".join(_fmt_complex(p) for p in model.poles())
        print(f"{name:<16} {model!s:<58} {model.dc_gain:>9.4f}  {poles}")
    return 0


def _fmt_complex(p: complex) -> str:
    if abs(p.imag) < 1e-12:
        return f"{p.real:.4g}"
    return f"{p.real:.4g}{p.imag:+.4g}j"


def _chains(args: argparse.Namespace) -> tuple[ActuatorChain, SensorChain]:
    from ..plants import ActuatorChain, SensorChain

    v_max = None if args.no_saturation else args.v_max
    bits = None if (args.pwm_bits == 0 or v_max is None) else args.pwm_bits
    act = ActuatorChain(v_max=v_max, pwm_bits=bits)
    sen = SensorChain(
        counts_per_rev=args.encoder_cpr or None,
        noise_std_rad=args.noise_std_rad,
        delay_samples=args.delay_samples,
    )
    return act, sen


def _cmd_step(args: argparse.Namespace) -> int:
    import numpy as np

    from ..control import make_controller, parse_gains
    from ..metrics import json_value
    from ..sim import MAX_PROBED_DELAY, step_response

    plant = parse_plant(args.plant)
    gains = parse_gains(args.gains)
    # The horizon and the step (positive, dt <= t_end, a bounded number of samples) are
    # checked once, where the response's time grid is built (imrac.sim.sample_times).
    if args.delay_samples < 0 or args.delay_samples > MAX_PROBED_DELAY:
        raise UsageError(f"--delay-samples must be between 0 and {MAX_PROBED_DELAY}")
    if args.seed is not None and not (args.sampled and args.noise_std_rad > 0):
        raise UsageError("--seed seeds the measurement noise: it needs --sampled --noise-std-rad")
    if args.no_saturation and (args.v_max != SUPPLY_V or args.pwm_bits != 8):
        # Without a voltage limit there is no PWM range either: both would be ignored.
        raise UsageError("--v-max and --pwm-bits have no effect with --no-saturation")
    if args.plot is not None:
        check_output_file(args.plot, "--plot", (".png",))
    v_max = None if args.no_saturation else args.v_max
    controller = make_controller(args.controller, gains, dt=args.dt, u_max=v_max)
    if args.sampled:
        act, sen = _chains(args)
        rng = np.random.default_rng(args.seed or 0) if sen.needs_rng else None
        resp = step_response(
            plant, controller, t_end=args.t_end, dt=args.dt, view="sampled",
            actuator=act, sensor=sen, rng=rng,
        )  # fmt: skip
    else:
        if _chain_flags_given(args):
            raise UsageError("actuator/sensor options need --sampled")
        resp = step_response(plant, controller, t_end=args.t_end, dt=args.dt)
    rec = _step_record(resp)
    rec.update(
        plant=plant.name or str(plant),
        controller=args.controller.lower(),
        gains=gains,
        view=resp.view,
        t_end_s=args.t_end,
        dt_s=args.dt,
    )
    if args.plot is not None:
        from ..plotting import save_figure, step_figure

        label = f"{args.controller.lower()} {args.gains}"
        save_figure(step_figure([(rec["plant"], resp, [label])]), args.plot)
    if args.json:
        print(json.dumps(json_value(rec), indent=2))
    else:
        _print_step_table([rec])
    return 0


def _chain_flags_given(args: argparse.Namespace) -> bool:
    return bool(
        args.no_saturation
        or args.v_max != SUPPLY_V
        or args.pwm_bits != 8
        or args.encoder_cpr
        or args.noise_std_rad
        or args.delay_samples
    )


def _num(v: Any, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        width = int("".join(c for c in fmt.split(".")[0] if c.isdigit()) or 0)
        return "—".rjust(width)
    return format(v, fmt)


def _print_step_table(records: Sequence[dict[str, Any]]) -> None:
    head = (
        f"{'plant':<15} {'controller':<28} {'stable':<6} {'rise s':>7} {'settle s':>8} "
        f"{'OS %':>7} {'ss err':>9} {'AE':>8} {'ITAE':>9}"
    )
    print(head)
    print("-" * len(head))
    for r in records:
        ctrl = r.get("label") or f"{r['controller']} " + ",".join(
            f"{k}={v:g}" for k, v in r["gains"].items()
        )
        print(
            f"{r['plant']:<15} {ctrl:<28} {('yes' if r['stable'] else 'NO'):<6} "
            f"{_num(r['rise_time_s'], '7.4f')} {_num(r['settling_time_s'], '8.4f')} "
            f"{_num(r['overshoot_pct'], '7.2f')} {_num(r['steady_state_error'], '9.2e')} "
            f"{_num(r['ae'], '8.4f')} {_num(r['itae'], '9.4f')}"
        )


def parse_bounds(text: str, names: Sequence[str]) -> Bounds:
    """``"K=0:10,Lambda=0:25"`` -> :class:`Bounds` (every gain of the controller, once)."""
    import numpy as np

    from ..tuning import Bounds

    spans: dict[str, tuple[float, float]] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        key, sep, rng = item.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2:
            raise UsageError(f"--bounds item {shown(item, 40)} is not of the form NAME=LO:HI")
        canon = next((n for n in names if n.lower() == key.strip().lower()), None)
        if canon is None:
            raise UsageError(f"--bounds: {shown(key.strip(), 40)} is not a gain of this "
                             f"controller ({', '.join(names)})")  # fmt: skip
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError:
            raise UsageError(
                f"--bounds for {canon}: {shown(rng, 40)} is not LO:HI numbers"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise UsageError(f"--bounds for {canon} must be finite")
        if lo > hi:
            raise UsageError(f"--bounds for {canon}: lower {lo:g} is above upper {hi:g}")
        if canon in spans:
            raise UsageError(f"--bounds: {canon} given twice")
        spans[canon] = (lo, hi)
    missing = [n for n in names if n not in spans]
    if missing:
        raise UsageError(f"--bounds needs every gain: missing {', '.join(missing)}")
    return Bounds(
        np.array([spans[n][0] for n in names]), np.array([spans[n][1] for n in names]), tuple(names)
    )


def _cmd_tune(args: argparse.Namespace) -> int:
    import numpy as np

    from ..control import format_gains, make_controller
    from ..metrics import json_value
    from ..plants import ActuatorChain
    from ..sim import step_response
    from ..tuning import GAOptions, PSOOptions, TuningError, tune

    plant = parse_plant(args.plant)
    names = CONTROLLER_GAINS[args.controller]
    if args.population is not None and args.population < 2:
        raise UsageError(f"--population must be at least 2, got {args.population}")
    if args.iterations is not None and args.iterations < 1:
        raise UsageError(f"--iterations must be at least 1, got {args.iterations}")
    search = args.method in ("ga", "pso", "de")
    if not search and (args.bounds or args.population is not None or args.iterations is not None
                       or args.seed is not None):  # fmt: skip
        raise UsageError(
            "--bounds, --population, --iterations and --seed apply to ga, pso and de only"
        )
    seed = 0 if args.seed is None else args.seed
    if args.plot is not None:
        check_output_file(args.plot, "--plot", (".png",))
    bounds = parse_bounds(args.bounds, names) if args.bounds else None
    ga_opts = pso_opts = None
    de_opts: dict[str, Any] = {}
    try:  # the options check their sizes; the message names the flags that set them
        if args.method == "ga":
            ga_opts = GAOptions(
                population=args.population or 40, generations=args.iterations or 400
            )
        elif args.method == "pso":
            pso_opts = PSOOptions(
                particles=args.population or 30, iterations=args.iterations or 150
            )
    except TuningError as exc:
        raise UsageError(f"--population / --iterations: {exc}") from None
    if args.method == "de":
        de_opts = {"popsize": args.population or 15, "maxiter": args.iterations or 200}
    result = tune(
        plant, args.method, controller=args.controller, criterion=args.objective,
        t_end=args.t_end, dt=args.dt, saturate=args.saturate, bounds=bounds,
        rng=np.random.default_rng(seed), ga_options=ga_opts, pso_options=pso_opts,
        de_options=de_opts,
    )  # fmt: skip
    rec = result.to_dict()
    rec.update(plant=plant.name or str(plant), seed=seed, t_end_s=args.t_end, dt_s=args.dt)
    if args.saturate:  # the loop the objective scored: sampled, ±12 V, no PWM quantisation
        resp = step_response(
            plant, make_controller(args.controller, result.gains), t_end=args.t_end,
            dt=args.dt, view="sampled", actuator=ActuatorChain(pwm_bits=None),
        )  # fmt: skip
    else:
        resp = step_response(
            plant, make_controller(args.controller, result.gains), t_end=args.t_end, dt=args.dt
        )
    rec["step_response"] = {
        k: v for k, v in _step_record(resp).items() if k in ("rise_time_s", "ae", "stable")
    }
    if args.plot is not None:
        from ..plotting import save_figure, tuning_figure

        save_figure(tuning_figure(result, resp), args.plot)
    if args.json:
        print(json.dumps(json_value(rec), indent=2))
        return 0
    # The gains as --gains reads them (imrac.control.format_gains): pasted back, bit for bit.
    print(f"{rec['plant']}: {args.method} -> {args.controller} {format_gains(result.gains)}")
    print(
        f"{args.objective.upper()} = {result.objective:.6g}"
        f"{' (saturated loop)' if args.saturate else ''}; {result.evaluations} evaluations "
        f"in {result.wall_time_s:.2f} s"
    )
    if "kcr" in rec:
        line = f"Kcr = {rec['kcr']:.6g}, Tu = {rec['tu_s']:.6g} s"
        if rec.get("kcr_analytic") is not None:
            line += f" (analytic {rec['kcr_analytic']:.6g}, {rec['tu_analytic_s']:.6g} s)"
        print(line)
    if rec.get("at_bound"):
        print(f"note: optimum on the search-box boundary: {', '.join(rec['at_bound'])}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from ..control import make_controller
    from ..papers import PAPER_GAINS
    from ..plants import get_preset
    from ..sim import step_response

    out = check_output_dir(args.out, "--out")
    print("Preset joint models (coefficients as printed in the papers)\n")
    _cmd_plants(argparse.Namespace(json=False))
    print(
        "\nUnit-step response, continuous closed loop C G/(1 + C G) exact at 1 ms samples, "
        "10 s horizon,\nwith the gains printed in the papers (no tuning yet)\n"
    )
    records = []
    panels = []
    for name, entries in PAPER_GAINS.items():
        kinds = {kind for kind, _, _ in entries}
        assert len(kinds) == 1, "one controller kind per plant, so one batched call"
        kind = kinds.pop()
        batch = {g: [e[2][g] for e in entries] for g in entries[0][2]}
        resp = step_response(get_preset(name), make_controller(kind, batch), t_end=10.0, dt=1e-3)
        labels = [f"{kind.upper()} {source}" for _, source, _ in entries]
        for i, (_, source, gains) in enumerate(entries):
            rec = _step_record(resp, i)
            rec.update(plant=name, controller=kind, gains=gains, label=f"{kind} {source}")
            records.append(rec)
        panels.append((name, resp, labels))
    _print_step_table(records)
    from ..plotting import save_figure, step_figure

    png = save_figure(step_figure(panels), out / "step_responses.png")
    print(f"\nwrote {png}")
    return 0


def add_plant_parsers(sub: Any) -> None:
    """Register ``imrac plants``, ``step``, ``tune`` and ``demo``."""
    sp = sub.add_parser("plants", help="list the preset joint models with coefficients and poles")
    sp.add_argument("--json", action="store_true", help="print JSON")
    sp.set_defaults(func=_cmd_plants)

    ss = sub.add_parser("step", help="unit-step response and metrics of plant + controller")
    ss.add_argument("--plant", required=True, help="preset name, b,a1,a2,a3,a4 or file:model.json")
    ss.add_argument("--controller", required=True, type=str.lower, choices=list(CONTROLLER_GAINS))
    ss.add_argument(
        "--gains", required=True, help="e.g. K=1.6017,Lambda=2.1741 or Kp=..,Ki=..,Kd=.."
    )
    ss.add_argument("--t-end", type=number_arg("--t-end"), default=10.0, help="horizon [s]")
    ss.add_argument("--dt", type=number_arg("--dt"), default=1e-3, help="sample period [s]")
    ss.add_argument("--sampled", action="store_true", help="sampled-data loop (ZOH, PWM, ...)")
    ss.add_argument("--v-max", type=number_arg("--v-max"), default=SUPPLY_V, help="supply [V]")
    ss.add_argument("--no-saturation", action="store_true", help="sampled: no voltage limit")
    ss.add_argument("--pwm-bits", type=int, default=8, help="sampled: PWM bits (0 = off)")
    ss.add_argument("--encoder-cpr", type=int, default=0, help="sampled: encoder counts/rev")
    ss.add_argument(
        "--noise-std-rad", type=number_arg("--noise-std-rad"), default=0.0,
        help="sampled: measurement noise std [rad]",
    )  # fmt: skip
    ss.add_argument("--delay-samples", type=int, default=0, help="sampled: sensor delay")
    ss.add_argument("--seed", type=seed_arg, help="sampled: noise seed (default 0)")
    ss.add_argument("--json", action="store_true", help="print one JSON object")
    ss.add_argument("--plot", metavar="FILE.png", help="write the response as PNG")
    ss.set_defaults(func=_cmd_step)

    st = sub.add_parser("tune", help="tune PD/PID gains: Z-N, relay, GA, PSO, DE")
    st.add_argument("--plant", required=True, help="preset name, b,a1,a2,a3,a4 or file:model.json")
    st.add_argument("--method", required=True, type=str.lower, choices=list(METHODS))
    st.add_argument("--controller", type=str.lower, choices=list(CONTROLLER_GAINS), default="pd")
    st.add_argument("--objective", type=str.lower, choices=list(CRITERIA), default="itae")
    st.add_argument("--t-end", type=number_arg("--t-end"), default=10.0, help="horizon [s]")
    st.add_argument("--dt", type=number_arg("--dt"), default=1e-3, help="sample period [s]")
    st.add_argument("--seed", type=seed_arg, help="random seed (ga, pso, de; default 0)")
    st.add_argument(
        "--saturate", action="store_true", help="actuator-aware: ±12 V saturated sampled loop"
    )
    st.add_argument("--bounds", help="search box, e.g. K=0:10,Lambda=0:25 (ga, pso, de)")
    st.add_argument("--population", type=int, help="GA genes / PSO particles / DE popsize")
    st.add_argument("--iterations", type=int, help="GA generations / PSO, DE iterations")
    st.add_argument("--json", action="store_true", help="print one JSON object")
    st.add_argument("--plot", metavar="FILE.png", help="convergence and step response as PNG")
    st.set_defaults(func=_cmd_tune)


def add_demo_parser(sub: Any) -> None:
    """Register ``imrac demo`` (listed last: the main job on embedded defaults)."""
    sd = sub.add_parser("demo", help="main job: presets, step table with the papers' gains, PNG")
    sd.add_argument("--out", default="demo-output", help="output directory for the PNG")
    sd.set_defaults(func=_cmd_demo)
