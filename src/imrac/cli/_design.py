"""``imrac design``: IMRAC designed for the user's joint models on the loop that runs, written
as a controller file (CLI adapter).

The other commands read controller files with :func:`imrac.cli._common.load_controller_file`;
with no file, ``--controller imrac`` uses the design cache (:func:`imrac.store.cached_design`).
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

from .._outputs import atomic_write_text, check_output_file
from ..defaults import MAX_AMPLITUDE, MIN_DESIGN_AMPLITUDE
from ._common import UsageError, design_progress, joint_model_args, number_arg, seed_arg

if TYPE_CHECKING:
    from ..plants import JointModel

__all__ = ["add_design_parser"]


def add_design_parser(sub: Any) -> None:
    """Register ``imrac design``."""
    d = sub.add_parser("design", help="design IMRAC for your joint models on the loop that runs")
    d.add_argument(
        "--plant",
        default="amiri2023",
        choices=["amiri2023", "amiri2019"],
        help="joint-model family (and default law: pd for 2023, pid for 2019)",
    )
    d.add_argument("--hip-model", help="hip model instead of the family's: preset, b,a1..a4, file:")
    d.add_argument("--knee-model", help="knee model instead of the family's (as --hip-model)")
    d.add_argument("--rate", type=number_arg("--rate", 50, 20_000, strict=False), default=1000.0,
                   help="control rate of the loop that will run, Hz")  # fmt: skip
    d.add_argument("--law", choices=["pd", "pid"], help="pd (2023 MIT rule) or pid (2019)")
    d.add_argument("--method", choices=["pso", "ga", "de"], default="pso")
    d.add_argument("--seed", type=seed_arg, default=0)
    d.add_argument(
        "--amplitude",
        type=number_arg("--amplitude", MIN_DESIGN_AMPLITUDE, MAX_AMPLITUDE, strict=False),
        default=1.0,
        help="walk amplitude of the objective (share of normal gait)",
    )
    d.add_argument("--stride", type=number_arg("--stride", 0.5, 10, strict=False), default=2.5,
                   help="stride period, s")  # fmt: skip
    d.add_argument("--encoder-cpr", type=int, default=8192, help="encoder counts per revolution")
    d.add_argument("--out", default="controller.json", help="controller file to write")
    d.add_argument("--plot", help="PNG: search convergence and the designed walk")
    d.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    d.set_defaults(func=_cmd_design)


def _models(args: argparse.Namespace) -> dict[str, JointModel]:
    from ..plants import preset_family

    models = dict(preset_family(args.plant))
    models.update(joint_model_args(args))
    return models


def _cmd_design(args: argparse.Namespace) -> int:
    from ..control import format_gains
    from ..experiments import (
        DesignSettings,
        GaitExperiment,
        SpecError,
        design_controller,
        models_digest,
    )
    from ..metrics import json_value

    if not 0 <= args.encoder_cpr <= 2**24:
        raise UsageError(f"--encoder-cpr must be in [0, 16777216], got {args.encoder_cpr}")
    out = check_output_file(args.out, "--out")
    plot = check_output_file(args.plot, "--plot", (".png",)) if args.plot else None
    models = _models(args)
    law = args.law or ("pd" if args.plant == "amiri2023" else "pid")
    try:
        settings = DesignSettings(
            law=law, rate_hz=args.rate, method=args.method, seed=args.seed,
            amplitude=args.amplitude, stride_s=args.stride, encoder_cpr=args.encoder_cpr,
        )  # fmt: skip
    except SpecError as exc:
        raise UsageError(str(exc)) from None
    from .. import __version__

    result = design_controller(models, settings, version=__version__, progress=design_progress)
    atomic_write_text(out, result.spec.to_json())
    if plot is not None:
        from ..experiments import run_gait_experiment
        from ..plotting import design_figure, save_figure

        walk = run_gait_experiment(GaitExperiment(
            family=args.plant, controllers=("imrac",), design=result.spec, dt=settings.dt,
            stride_s=settings.stride_s, amplitude=settings.amplitude,
            duration_s=4 * settings.stride_s, models=models, encoder_cpr=settings.encoder_cpr,
        ))  # fmt: skip
        save_figure(design_figure(result, walk), plot)
    fig = result.figures
    if args.json:
        print(json.dumps(json_value({"out": str(out), **result.to_dict()}), indent=2))
        return 0
    print(f"IMRAC designed for {args.plant} models {models_digest(models)} at {args.rate:g} Hz "
          f"({args.method}, seed {args.seed}, {fig['wall_time_s']:.1f} s)")  # fmt: skip
    for j, f in fig["joints"].items():
        print(f"  {j:<5} {format_gains(f['gains'])}; |z|max {f['pole_radius']:.4f}, "
              f"GM {f['gain_margin_db']:.1f} dB, "
              f"PM {f['phase_margin_deg']:.1f} deg")  # fmt: skip
    r = fig["rates"]
    print(f"  adaptation: c = {r['chosen_c']:g} (rates = c x gains); worst-case walk error ratio "
          f"{r['chosen']['worst_error_ratio']:.4f} vs {r['fixed']['worst_error_ratio']:.4f} fixed"
          f"{'' if r['adaptation_helps'] else ' (adaptation does not lower it here)'}")  # fmt: skip
    if fig["optimum_on_bound"]:
        print(
            f"  note: optimum still on the search box bound: {', '.join(fig['optimum_on_bound'])}"
        )
    print(f"wrote {out}")
    return 0
