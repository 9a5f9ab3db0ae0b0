"""Build a controller from a name and a mapping of gain names (CLI, web forms, configs)."""

from __future__ import annotations

import reprlib
from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from .._choices import CONTROLLER_GAINS as CONTROLLER_GAINS
from ._pid import PD, PID, ControllerError

__all__ = ["CONTROLLER_GAINS", "make_controller", "parse_gains"]

# Canonical gain names per controller: CONTROLLER_GAINS; the spellings accepted for them.
_ALIASES = {
    "k": "K",
    "lambda": "Lambda",
    "λ": "Lambda",
    "kp": "Kp",
    "ki": "Ki",
    "kd": "Kd",
}


def parse_gains(text: str) -> dict[str, float]:
    """Parse ``"K=1.6017,Lambda=2.1741"`` into ``{"K": 1.6017, "Lambda": 2.1741}``.

    Raises
    ------
    ControllerError
        On a malformed item, an unknown gain name, a repeated name or a non-finite value.
    """
    out: dict[str, float] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        if "=" not in item:
            raise ControllerError(f"gain {reprlib.repr(item)} is not of the form NAME=VALUE")
        key, _, raw = item.partition("=")
        canon = _ALIASES.get(key.strip().lower())
        if canon is None:
            raise ControllerError(
                f"unknown gain name {reprlib.repr(key.strip())}; "
                "known: K, Lambda (pd), Kp, Ki, Kd (pid)"
            )
        try:
            value = float(raw)
        except ValueError:
            raise ControllerError(
                f"gain {canon} value {reprlib.repr(raw.strip())} is not a number"
            ) from None
        if not np.isfinite(value):
            # reprlib: a 400-digit number that overflows to inf is shown abbreviated.
            raise ControllerError(f"gain {canon} must be finite, got {reprlib.repr(raw.strip())}")
        if canon in out:
            raise ControllerError(f"gain {canon} given twice")
        out[canon] = value
    return out


def make_controller(
    kind: str, gains: Mapping[str, ArrayLike], *, dt: float = 1e-3, **options: float | None
) -> PD | PID:
    """Controller ``kind`` (``"pd"`` or ``"pid"``) with the named gains.

    Parameters
    ----------
    kind : str
        ``"pd"`` (gains K, Lambda) or ``"pid"`` (gains Kp, Ki, Kd).
    gains : mapping
        Gain name -> value (scalar or batch).  Every gain of the kind must be present.
    dt : float
        Control period in s.
    **options
        ``derivative_filter_s`` and ``u_max``; anything else is rejected.
    """
    key = kind.lower()
    if key not in CONTROLLER_GAINS:
        raise ControllerError(f"unknown controller {kind!r}; known: {', '.join(CONTROLLER_GAINS)}")
    bad = set(options) - {"derivative_filter_s", "u_max"}
    if bad:
        raise ControllerError(f"unknown controller option(s): {', '.join(sorted(bad))}")
    names = CONTROLLER_GAINS[key]
    extra = set(gains) - set(names)
    if extra:
        raise ControllerError(
            f"gain(s) {', '.join(sorted(extra))} do not belong to a {key} controller "
            f"(it takes {', '.join(names)})"
        )
    missing = [n for n in names if n not in gains]
    if missing:
        raise ControllerError(f"{key} controller needs gain(s) {', '.join(missing)}")
    kw: dict[str, float | None] = dict(options)
    if key == "pd":
        return PD(gains["K"], gains["Lambda"], dt=dt, **kw)  # type: ignore[arg-type]
    return PID(gains["Kp"], gains["Ki"], gains["Kd"], dt=dt, **kw)  # type: ignore[arg-type]
