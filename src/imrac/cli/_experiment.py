"""``imrac experiment gait``: the walking experiments of both papers (CLI adapter)."""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._choices import FAMILY_GAINS
from .._outputs import check_output_dir
from ..defaults import MAX_AMPLITUDE
from ._common import UsageError, joint_gains, joint_model_args, number_arg, seed_arg, with_design

if TYPE_CHECKING:
    from ..experiments import GaitExperiment, GaitResult

__all__ = ["add_experiment_parser", "write_gait_outputs"]


def _model(text: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """``"100/1,20,100"`` -> ``((100,), (1, 20, 100))``."""
    num_s, sep, den_s = text.partition("/")
    if not sep:
        raise UsageError("--reference-model must be NUM/DEN, e.g. 100/1,20,100")
    try:
        num = tuple(float(v) for v in num_s.split(","))
        den = tuple(float(v) for v in den_s.split(","))
    except ValueError:
        raise UsageError(f"--reference-model {text!r}: coefficients must be numbers") from None
    return num, den


def add_experiment_parser(sub: Any) -> None:
    """Register ``experiment gait`` on the ``imrac`` sub-parser collection."""
    se = sub.add_parser("experiment", help="the papers' walking experiments (virtual exoskeleton)")
    kinds = se.add_subparsers(dest="experiment", required=True, parser_class=type(se))
    g = kinds.add_parser("gait", help="walk with MRAC / IMRAC-ZN / IMRAC / PD / PID")
    g.add_argument("--plant", default="amiri2023", choices=list(FAMILY_GAINS),
                   help="joint-model family")  # fmt: skip
    g.add_argument("--hip-model", help="hip model instead of the family's: preset, b,a1..a4, file:")
    g.add_argument("--knee-model", help="knee model instead of the family's (as --hip-model)")
    g.add_argument("--truth", choices=["nonlinear", "linear"], default="nonlinear")
    g.add_argument("--controllers", default="mrac,imrac-zn,imrac")
    g.add_argument("--duration", type=number_arg("--duration", 0), default=78.0, help="s")
    g.add_argument("--stride", type=number_arg("--stride", 0), default=2.5, help="stride period, s")
    g.add_argument("--amplitude", type=number_arg("--amplitude", 0, MAX_AMPLITUDE, strict=False),
                   default=1.0, help="share of normal range")  # fmt: skip
    g.add_argument("--trajectory-csv", help="reference CSV (t_s, hip_deg|hip_rad, knee_...)")
    g.add_argument(
        "--rates",
        help="adaptation rates by gain, e.g. K=1,Lambda=1 (both joints) or "
        "hip:K=1,Lambda=1;knee:K=2,Lambda=2",
    )
    g.add_argument(
        "--reference-model", metavar="NUM/DEN",
        help="adaptive controllers' reference model: 2019, 2023 or NUM/DEN (e.g. 100/1,20,100)",
    )  # fmt: skip
    g.add_argument("--robust", action="store_true", help="robust MIT rule (beyond the papers)")
    g.add_argument("--controller-file", help="the designed IMRAC (imrac design) for imrac/pd")
    g.add_argument("--seed", type=seed_arg, default=0)
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.add_argument("--out", help="directory for stats.json and the figures")
    g.set_defaults(func=run_from_args)


def _refuse_unused(args: argparse.Namespace, controllers: tuple[str, ...]) -> None:
    """A flag that none of ``controllers`` would use is refused, never silently ignored."""
    from ..experiments import ADAPTIVE

    adaptive = set(ADAPTIVE) & set(controllers)
    # An empty value is given too (and refused where it is read), never silently dropped.
    for flag, given in (("--rates", args.rates is not None),
                        ("--reference-model", args.reference_model is not None),
                        ("--robust", args.robust)):  # fmt: skip
        if given and not adaptive:
            raise UsageError(
                f"{flag} applies to the adaptive controllers ({', '.join(ADAPTIVE)}); "
                "--controllers has none"
            )
    if args.controller_file is not None and not {"imrac", "pd"} & set(controllers):
        raise UsageError(
            "--controller-file is used by the imrac and pd controllers only; none is in "
            "--controllers"
        )


def build_config(args: argparse.Namespace) -> GaitExperiment:
    """Validated settings from the command line (raises on bad input, before any work): the
    flags' syntax here (``--amplitude`` by its type), the values where the experiment is
    built."""
    from ..experiments import GaitExperiment, parse_controllers
    from ..trajectories import load_trajectory_csv, read_trajectory_text

    controllers = parse_controllers(args.controllers)
    _refuse_unused(args, controllers)
    reference = None
    if args.trajectory_csv:
        text = read_trajectory_text(args.trajectory_csv, "--trajectory-csv")
        reference = load_trajectory_csv(text, dt=1e-3, duration_s=args.duration)
    rates = None
    if args.rates is not None:
        # Syntax here; the values (finite, >= 0) where the experiment is built.
        rates = joint_gains("--rates", args.rates, args.plant, what="adaptation rate")
    options = None
    if args.robust:
        from ..experiments import robust_options

        options = robust_options(args.plant)
    kw: dict[str, Any] = {}
    if options is not None:
        kw["options"] = options
    if args.reference_model is not None:
        rm = args.reference_model.strip()
        kw["reference_model"] = rm if rm in ("2019", "2023") else _model(rm)
    models = joint_model_args(args)
    if models:
        kw["models"] = models
    return GaitExperiment(
        family=args.plant, truth=args.truth, controllers=controllers, reference=reference,
        stride_s=args.stride, amplitude=args.amplitude, duration_s=args.duration,
        rates=rates, seed=args.seed, **kw,
    )  # fmt: skip


def write_gait_outputs(result: GaitResult, out: Path) -> list[Path]:
    """``stats.json`` and the figures, written into a temporary folder then moved into
    place, so ``out`` never holds half the outputs."""
    import shutil
    import tempfile

    from ..plotting import gait_figures, save_figure

    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-experiment-", dir=out.parent))
    try:
        (tmp / "stats.json").write_text(json.dumps(result.to_dict(), indent=2) + "\n")
        for name, fig in gait_figures(result).items():
            save_figure(fig, tmp / f"{name}.png")
        out.mkdir(exist_ok=True)
        written = []
        for f in sorted(tmp.iterdir()):
            os.replace(f, out / f.name)
            written.append(out / f.name)
        return written
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def run_from_args(args: argparse.Namespace) -> int:
    from ..adaptive import AdaptiveError
    from ..experiments import run_gait_experiment
    from ..metrics import json_value
    from ..trajectories import TrajectoryError

    """The ``experiment gait`` command."""
    if args.out is not None:
        out = check_output_dir(args.out, "--out")
        if not (out.parent if str(out.parent) else Path(".")).is_dir():
            raise UsageError(f"--out: directory {str(out.parent)[:120]} does not exist")
    try:
        cfg = build_config(args)
    except (TrajectoryError, AdaptiveError) as exc:
        raise UsageError(str(exc)) from None

    cfg = with_design(cfg, args.controller_file)
    result = run_gait_experiment(cfg)
    if args.out is not None:
        write_gait_outputs(result, Path(args.out))
    summary = result.to_dict()
    if args.json:
        print(json.dumps(json_value(summary), indent=2))
        return 0
    print(f"{cfg.family} walking, {cfg.truth} truth, {cfg.duration_s:g} s at 1 kHz")
    print(f"{'controller':<12} {'joint':<5} {'ME':>8} {'AE':>8} {'RMS':>8}   (rad)")
    for c, joints in result.stats.items():
        for j, s in joints.items():
            cells = [
                "     —  " if s[k] is None or not math.isfinite(s[k]) else f"{s[k]:8.4f}"
                for k in ("me", "ae", "rms")
            ]
            print(f"{c:<12} {j:<5} {' '.join(cells)}")
    print(f"max |voltage| {result.max_abs_voltage_v:.2f} V; diverged: {result.diverged or 'none'}")
    if args.out is not None:
        print(f"wrote {args.out}/stats.json and figures")
    return 0
