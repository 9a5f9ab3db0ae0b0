"""One place for the argument checks every room makes (harold's ``_arg_utils`` style): each
room raises its own error class (an :class:`~imrac.errors.InputError`) with the same words.

Imports nothing but :mod:`imrac.errors`: any room may use it.
"""

from __future__ import annotations

import math

from .errors import InputError

__all__ = ["check_period"]


def check_period(
    dt: object, error: type[InputError] = InputError, what: str = "control period dt",
    at_most: float | None = None,
) -> float:  # fmt: skip
    """``dt`` as a float of seconds, positive and finite (and at most ``at_most``), or
    ``error`` naming ``what``.

    Examples
    --------
    >>> check_period(1e-3)
    0.001
    >>> check_period(0.0)
    Traceback (most recent call last):
    ...
    imrac.errors.InputError: control period dt must be positive, got 0.0
    """
    try:
        value = float(dt)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise error(f"{what} must be a number of seconds, got {dt!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise error(f"{what} must be positive, got {dt!r}")
    if at_most is not None and value > at_most:
        raise error(f"{what} must be at most {at_most:g} s, got {dt!r}")
    return value
