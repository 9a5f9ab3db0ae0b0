"""Argument types shared by every ``imrac`` sub-command (one converter for numeric flags)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from .errors import InputError

__all__ = ["UsageError", "int_arg", "number_arg", "record_id", "seed_arg"]


class UsageError(InputError):
    """Bad command-line input, of any command: reported as one line, exit status 2."""


def number_arg(
    name: str, lo: float | None = None, hi: float | None = None, strict: bool = True
) -> Callable[[str], float]:
    """An argparse ``type`` for a finite number flag ``name`` within optional bounds.

    ``lo`` is exclusive when ``strict`` (``--rate 0`` refused), inclusive otherwise; ``hi`` is
    inclusive.  A bad value becomes argparse's one-line error (exit status 2 from the CLI).

    Examples
    --------
    >>> number_arg("--rate", 0)("1000")
    1000.0
    """

    def conv(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if lo is not None and (v <= lo if strict else v < lo):
            what = ("positive" if lo == 0 else f"> {lo:g}") if strict else f">= {lo:g}"
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"{name} must be <= {hi:g}, got {text!r}")
        return v

    return conv


def seed_arg(text: str) -> int:
    """An argparse ``type`` for ``--seed``: an integer in [0, 2**32).

    Examples
    --------
    >>> seed_arg("7")
    7
    """
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be an integer, got {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"--seed must be in 0..4294967295, got {text!r}")
    return v


def record_id(name: str) -> Callable[[str], int]:
    """An argparse ``type`` for a database record number ``name`` (``--patient-id``,
    ``--session``): an integer in [1, 2**63), what every store's INTEGER key holds.

    Examples
    --------
    >>> record_id("--session")("3")
    3
    """
    return int_arg(name, 1, 2**63 - 1)


def int_arg(name: str, lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type`` for an integer flag ``name`` in ``[lo, hi]``.

    Examples
    --------
    >>> int_arg("--counts-per-rev", 1, 2**24)("8192")
    8192
    """

    def conv(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            msg = f"{name} must be an integer, got {text[:40]!r}"
            raise argparse.ArgumentTypeError(msg) from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{name} must be in {lo}..{hi}, got {text[:40]}")
        return v

    return conv
