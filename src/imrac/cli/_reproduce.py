"""``imrac reproduce``: the papers' tables and figures recomputed, with every gap explained
(CLI adapter of :mod:`imrac.reproduce`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from .._outputs import check_output_dir
from ._common import UsageError, seed_arg

__all__ = ["add_reproduce_parser"]


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from ..metrics import json_value
    from ..reproduce import ReproduceError, main_summary, reproduce

    check_output_dir(args.out, "--out")
    try:
        result = reproduce(args.paper, Path(args.out), seed=args.seed)
    except ReproduceError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(json_value(result), indent=2))
    else:
        print(main_summary(result))
    return 0


def add_reproduce_parser(sub: Any) -> None:
    """Register ``imrac reproduce``."""
    sr = sub.add_parser("reproduce", help="recompute the papers' tables and figures: report")
    sr.add_argument("--paper", required=True, choices=["2019", "2023", "all"])
    sr.add_argument("--out", required=True, help="output directory (report.md, tables.json, PNGs)")
    sr.add_argument("--seed", type=seed_arg, default=0, help="seed of every GA/PSO run")
    sr.add_argument("--json", action="store_true", help="print tables.json content")
    sr.set_defaults(func=_cmd_reproduce)
