"""Command line: ``imrac plants``, ``step``, ``tune``, ``reproduce``, ``experiment``, ``run``,
``virtual-device``, ``relay``, ``sessions``, ``export``, ``identify``, ``excite``, ``campaign``,
``serve``, ``user add``, ``demo``.

Bad input ends with one line on stderr naming what is wrong and exit status 2; nothing is
written and nothing is simulated past the first error.

Building the parser imports no numerics (numpy, scipy, numba, the web stack): each command
imports what it runs, so ``imrac --help`` is immediate and ``imrac relay`` runs where only the
standard library and pyserial are installed (a Raspberry Pi).
"""

from __future__ import annotations

import argparse
import errno
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from ..errors import DeviceError, InputError
from ._campaign import add_campaign_parser
from ._common import EXIT_FAULT, EXIT_USAGE, UsageError
from ._design import add_design_parser
from ._experiment import add_experiment_parser
from ._identify import add_identify_parsers
from ._plants import add_demo_parser, add_plant_parsers
from ._reproduce import add_reproduce_parser
from ._runtime import add_runtime_parsers
from ._web import add_web_parsers

__all__ = ["EXIT_FAULT", "EXIT_USAGE", "build_parser", "main", "run"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    """The ``imrac`` argument parser: each command module registers its commands."""
    p = _Parser(
        prog="imrac", description="imrac: joint models, tuning, adaptive control, real-time runtime"
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add_plant_parsers(sub)  # plants, step, tune
    add_reproduce_parser(sub)
    add_design_parser(sub)
    add_experiment_parser(sub)
    add_runtime_parsers(sub)
    add_identify_parsers(sub)
    add_campaign_parser(sub)
    add_web_parsers(sub)
    add_demo_parser(sub)
    return p


_LIVE_COMMANDS = frozenset({"run", "virtual-device", "relay", "serve", "excite"})


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status.

    Warnings raised while a command runs are shown when it ends, and only if it did not end
    in a one-line usage error: bad input gets that line alone (a numpy RuntimeWarning about
    an overflow caused by the bad value would only bury it).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        _say_error(str(exc))
        return EXIT_USAGE
    if args.command in _LIVE_COMMANDS:
        return run(args)
    with warnings.catch_warnings(record=True) as caught:
        status = run(args)
    if status != EXIT_USAGE:
        for w in caught:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno, w.file, w.line)
    return status


MAX_ERROR_CHARS = 280
"""An error line is read at a glance: longer messages are cut (the start names the input)."""


def _say_error(message: str) -> None:
    """``imrac: error: message`` as one line of at most ~300 characters."""
    text = " ".join(message.split()) or "bad input"
    if len(text) > MAX_ERROR_CHARS:
        text = text[: MAX_ERROR_CHARS - 3] + "..."
    print(f"imrac: error: {text}", file=sys.stderr)


def _numeric_failures() -> tuple[type[BaseException], ...]:
    """Finite but absurd numbers reaching the arithmetic.  numpy's error only if numpy was
    loaded: a command that never loads it (``imrac relay`` on a Raspberry Pi) cannot raise it
    and must not import numpy to report its own error.  (An ``except`` clause's classes are
    evaluated only when an exception reaches it.)"""
    found: list[type[BaseException]] = [OverflowError, FloatingPointError, MemoryError]
    np = sys.modules.get("numpy")
    if np is not None:
        found.append(np.linalg.LinAlgError)
    return tuple(found)


def run(args: argparse.Namespace) -> int:
    """Run the command ``args`` were parsed for; its exit status (errors mapped as above)."""
    try:
        return int(args.func(args))
    except InputError as exc:  # every bad value, setting, file or flag (imrac.errors)
        _say_error(str(exc))
        return EXIT_USAGE
    except DeviceError as exc:  # a device or link failure the command did not report itself
        _say_error(str(exc))
        return EXIT_FAULT
    except _numeric_failures() as exc:
        # Finite but absurd numbers (e.g. a coefficient of 1e300) reach the linear algebra.
        _say_error(f"cannot simulate these values: {exc}")
        return EXIT_USAGE
    except BrokenPipeError:  # pragma: no cover - e.g. `imrac plants | head`
        return 0
    except OSError as exc:
        if exc.errno not in _NO_ROOM:
            raise
        # A disk, quota or file-size limit reached by a cache on the way (numba's, the
        # design cache's): one line naming the file, never a traceback.
        where = f"{exc.filename}: " if exc.filename else ""
        _say_error(f"cannot write {where}{exc.strerror or exc}")
        return EXIT_USAGE


_NO_ROOM = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS})
