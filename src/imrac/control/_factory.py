"""Build a controller from a name and a mapping of gain names (CLI, web forms, configs), and
the one text format of gains.

Gains as text are ``NAME=VALUE`` items separated by commas, ``K=1.6017,Lambda=2.1741``; per
joint, each joint's items after ``JOINT:`` and the joints separated by semicolons,
``hip:K=5.34,Lambda=19.9;knee:K=2.77,Lambda=8.92`` (items with no joint apply to every
joint).  :func:`format_gains` writes what :func:`parse_gains` reads, so a printed gain set
can be pasted back as a flag.  The rich form, with the models and the design behind the
gains, is the controller file (:class:`~imrac.experiments.ControllerSpec`).
"""

from __future__ import annotations

import reprlib
from collections.abc import Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._choices import CONTROLLER_GAINS as CONTROLLER_GAINS
from ._pid import PD, PID, ControllerError

__all__ = [
    "CONTROLLER_GAINS", "format_gains", "format_joint_gains", "make_controller", "parse_gains",
    "parse_joint_gains",
]  # fmt: skip

# Canonical gain names per controller: CONTROLLER_GAINS; the spellings accepted for them.
_ALIASES = {
    "k": "K",
    "lambda": "Lambda",
    "λ": "Lambda",
    "kp": "Kp",
    "ki": "Ki",
    "kd": "Kd",
}


def parse_gains(
    text: str, names: Sequence[str] | None = None, *, what: str = "gain"
) -> dict[str, float]:
    """Parse ``"K=1.6017,Lambda=2.1741"`` into ``{"K": 1.6017, "Lambda": 2.1741}``.

    Parameters
    ----------
    text : str
        ``NAME=VALUE`` items separated by commas; names in any case (``lambda``, ``λ``).
    names : sequence of str, optional
        The gains wanted, every one exactly once (e.g. ``("K", "Lambda")``); None: any of
        K, Lambda, Kp, Ki, Kd.
    what : str
        How the values are named in a message (``"gain"``, ``"adaptation rate"``).

    Raises
    ------
    ControllerError
        On a malformed item, an unknown gain name, a repeated name, a non-finite value, or
        (with ``names``) a gain missing.

    Examples
    --------
    >>> parse_gains("k=1.6017, lambda=2.1741")
    {'K': 1.6017, 'Lambda': 2.1741}
    """
    out: dict[str, float] = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        if "=" not in item:
            raise ControllerError(f"{what} {reprlib.repr(item)} is not of the form NAME=VALUE")
        key, _, raw = item.partition("=")
        canon = _ALIASES.get(key.strip().lower())
        if canon is None or (names is not None and canon not in names):
            known = ", ".join(names) if names is not None else "K, Lambda (pd), Kp, Ki, Kd (pid)"
            raise ControllerError(f"unknown gain name {reprlib.repr(key.strip())}; known: {known}")
        try:
            value = float(raw)
        except ValueError:
            raise ControllerError(
                f"{what} {canon} value {reprlib.repr(raw.strip())} is not a number"
            ) from None
        if not np.isfinite(value):
            # reprlib: a 400-digit number that overflows to inf is shown abbreviated.
            raise ControllerError(f"{what} {canon} must be finite, got {reprlib.repr(raw.strip())}")
        if canon in out:
            raise ControllerError(f"{what} {canon} given twice")
        out[canon] = value
    if names is not None:
        missing = [n for n in names if n not in out]
        if missing:
            raise ControllerError(f"{what}s need {', '.join(names)}: missing {', '.join(missing)}")
        out = {n: out[n] for n in names}
    return out


def parse_joint_gains(
    text: str, names: Sequence[str], joints: Sequence[str] = ("hip", "knee"), *,
    what: str = "gain",
) -> dict[str, dict[str, float]]:  # fmt: skip
    """Parse ``"hip:K=5.34,Lambda=19.9;knee:K=2.77,Lambda=8.92"`` into gains per joint.

    Items with no ``JOINT:`` apply to every joint (``"K=1,Lambda=1"`` for both); a joint
    named twice, or left without its gains, is refused.

    Raises
    ------
    ControllerError
        As :func:`parse_gains`, or for an unknown, repeated or missing joint.

    Examples
    --------
    >>> parse_joint_gains("hip:K=5.34,Lambda=19.9;knee:K=2.77,Lambda=8.92", ("K", "Lambda"))
    {'hip': {'K': 5.34, 'Lambda': 19.9}, 'knee': {'K': 2.77, 'Lambda': 8.92}}
    >>> parse_joint_gains("K=1,Lambda=2", ("K", "Lambda"))
    {'hip': {'K': 1.0, 'Lambda': 2.0}, 'knee': {'K': 1.0, 'Lambda': 2.0}}
    """
    example = ";".join(f"{j}:" + ",".join(f"{n}=.." for n in names) for j in joints)
    out: dict[str, dict[str, float]] = {}
    for part in filter(None, (p.strip() for p in text.split(";"))):
        joint, colon, items = part.partition(":")
        if not colon:
            key = part.partition("=")[0].strip().lower()
            if key in joints:  # "hip=5.34,19.9": values by position, which this format is not
                raise ControllerError(
                    f"{what}s {reprlib.repr(part)}: name each one, e.g. {example}"
                )
            for j in joints:
                if j in out:
                    raise ControllerError(f"{what}s for {j} given twice")
                out[j] = parse_gains(part, names, what=what)
            continue
        j = joint.strip().lower()
        if j not in joints:
            raise ControllerError(f"unknown joint {reprlib.repr(joint.strip())}; known: "
                                  f"{', '.join(joints)} (e.g. {example})")  # fmt: skip
        if j in out:
            raise ControllerError(f"{what}s for {j} given twice")
        out[j] = parse_gains(items, names, what=what)
    missing = [j for j in joints if j not in out]
    if missing:
        raise ControllerError(f"{what}s needed for {', '.join(missing)} (e.g. {example})")
    return {j: out[j] for j in joints}


def format_gains(gains: Mapping[str, float]) -> str:
    """``{"K": 1.6017, "Lambda": 2.1741}`` as ``"K=1.6017,Lambda=2.1741"`` (what
    :func:`parse_gains` reads back, bit for bit: the shortest repr of each value).

    Examples
    --------
    >>> format_gains({"K": 1.6017, "Lambda": 2.1741})
    'K=1.6017,Lambda=2.1741'
    """
    return ",".join(f"{k}={float(v)!r}" for k, v in gains.items())


def format_joint_gains(gains: Mapping[str, Mapping[str, float]]) -> str:
    """Gains per joint as ``"hip:K=5.34,Lambda=19.9;knee:K=2.77,Lambda=8.92"``
    (what :func:`parse_joint_gains` reads back).

    Examples
    --------
    >>> format_joint_gains({"hip": {"K": 5.34}, "knee": {"K": 2.77}})
    'hip:K=5.34;knee:K=2.77'
    """
    return ";".join(f"{j}:{format_gains(g)}" for j, g in gains.items())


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
