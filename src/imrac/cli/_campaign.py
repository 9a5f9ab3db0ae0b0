"""``imrac campaign``: robustness over perturbed plants (CLI adapter of :mod:`imrac.campaign`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from .._outputs import check_output_dir
from ._common import UsageError, number_arg, seed_arg, with_design

__all__ = ["add_campaign_parser"]


def _cmd_campaign(args: argparse.Namespace) -> int:
    from ..campaign import CampaignError, CampaignSpec, run_campaign
    from ..experiments import ADAPTIVE, ExperimentError, parse_controllers
    from ..metrics import json_value

    try:
        controllers = parse_controllers(args.controllers)
    except ExperimentError as exc:
        raise UsageError(str(exc)) from None
    fail = tuple(int(x) for x in args.fail_chunk) if args.fail_chunk else ()
    if args.resume and not args.out:
        raise UsageError("--resume needs --out (where the finished chunks are)")
    if args.controller_file is not None and not {"imrac", "pd"} & set(controllers):
        raise UsageError(
            "--controller-file is used by the imrac and pd controllers only; none is in "
            "--controllers"
        )
    if args.robust and not set(ADAPTIVE) & set(controllers):
        raise UsageError("--robust changes the adaptive controllers' MIT rule; "
                                 "--controllers has none")  # fmt: skip
    settings: dict[str, Any] = dict(
        family=args.plant, n_plants=args.n_plants, perturb=args.perturb,
        distribution=args.distribution, target=args.perturb_target, controllers=controllers,
        duration_s=args.duration, chunk=args.chunk, seed=args.seed,
        noise_std_rad=args.noise_std_rad, delay_samples=args.delay_samples,
        robust=args.robust, fail_chunks=fail,
    )  # fmt: skip
    try:
        CampaignSpec(**settings)  # every setting checked before the design is computed
    except CampaignError as exc:
        raise UsageError(str(exc)) from None
    out = None if not args.out else check_output_dir(args.out, "--out")
    if out is not None and not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise UsageError(f"--out: directory {str(out.parent)[:120]} does not exist")
    design = None
    if args.controller_file is not None or {"imrac", "pd"} & set(controllers):
        # Designed on the nominal models once, here; every chunk runs the same controller.
        from ..experiments import GaitExperiment

        try:
            cfg = with_design(GaitExperiment(
                family=args.plant, controllers=controllers, duration_s=args.duration,
                delay_samples=args.delay_samples, noise_std_rad=args.noise_std_rad,
            ), args.controller_file, quiet=args.quiet)  # fmt: skip
        except (UsageError, ExperimentError) as exc:
            raise UsageError(str(exc)) from None
        design = None if cfg.design is None else cfg.design.to_dict()
    try:
        spec = CampaignSpec(**settings, design=design)
    except CampaignError as exc:
        raise UsageError(str(exc)) from None
    try:
        result = run_campaign(
            spec, executor=args.executor, out=out, resume=args.resume,
            progress=None if args.quiet else sys.stderr,
        )  # fmt: skip
    except CampaignError as exc:
        raise UsageError(str(exc)) from None
    if out is not None and result.table:
        try:
            from ..plotting import campaign_figures, close_figure, save_figure
        except ImportError:  # pragma: no cover - matplotlib is an extra
            pass
        else:
            for name, fig in campaign_figures(result).items():
                save_figure(fig, out / f"{name}.png")
                close_figure(fig)
    d = result.to_dict()
    if args.json:
        print(json.dumps(json_value(d), indent=2))
    else:
        from ..campaign import summary_markdown

        print(summary_markdown(result))
        if out is not None:
            print(f"results in {out}/ (results.parquet, summary.json, summary.md, figures)")
    return 1 if result.failed else 0


def add_campaign_parser(sub: Any) -> None:
    """Register ``campaign``."""
    c = sub.add_parser("campaign", help="Monte Carlo robustness over perturbed plants")
    c.add_argument("--plant", default="amiri2023", help="nominal family: amiri2023|amiri2019")
    c.add_argument("--n-plants", type=int, default=1000)
    c.add_argument("--perturb", type=number_arg("--perturb"), default=0.2,
                   help="relative spread (0.2 = ±20 %%)")  # fmt: skip
    c.add_argument("--distribution", choices=["loguniform", "normal"], default="loguniform")
    c.add_argument(
        "--perturb-target", choices=["coefficients", "physical"], default="coefficients",
        help="scale the transfer-function coefficients of each joint (exact ZOH), or every "
        "link and motor parameter of the virtual leg, simulated through the nonlinear model",
    )  # fmt: skip
    c.add_argument("--controllers", default="mrac,imrac-zn,imrac")
    c.add_argument("--controller-file", help="the designed IMRAC (imrac design) for imrac/pd")
    c.add_argument("--duration", type=number_arg("--duration"), default=78.0, help="s of walking")
    c.add_argument("--executor", default="local", help="local | dask-local | dask://HOST:PORT")
    c.add_argument("--chunk", type=int, default=500, help="plants per chunk")
    c.add_argument("--seed", type=seed_arg, default=0)
    c.add_argument("--noise-std-rad", type=number_arg("--noise-std-rad"), default=2e-4)
    c.add_argument("--delay-samples", type=int, default=1)
    c.add_argument("--robust", action="store_true", help="robust MIT rule")
    c.add_argument("--out", help="directory: chunks, results.parquet, summary, figures")
    c.add_argument("--resume", action="store_true", help="skip the chunks already in --out")
    c.add_argument("--json", action="store_true")
    c.add_argument("--quiet", action="store_true", help="no progress bar")
    c.add_argument("--fail-chunk", action="append", help=argparse.SUPPRESS)  # tests only
    c.set_defaults(func=_cmd_campaign)
