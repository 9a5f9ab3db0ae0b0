"""Identification records: time, motor voltage, joint angle — validated before any fitting."""

from __future__ import annotations

import csv
import io
import math
import os
import reprlib
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..defaults import SUPPLY_V
from ..errors import InputError

FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_CSV_BYTES",
    "MAX_SAMPLES",
    "IdentificationData",
    "IdentificationError",
    "parse_identification_csv",
    "read_identification_csv",
]

MIN_SAMPLES = 200
"""Fewest samples worth identifying a third-order model from."""
MAX_SAMPLES = 1_000_000
"""Most samples identified from (16 min at 1 kHz; an excitation runs 30-120 s).  The fit's
memory and time grow with the record: a longer one is refused before it is read whole."""
MAX_CSV_BYTES = 100_000_000
"""Largest identification CSV read (1,000,000 rows of shortest round-trip floats are ~60 MB)."""


class IdentificationError(InputError):
    """A record or setting that cannot be identified from."""

    __module__ = "imrac.identify"


@dataclass(frozen=True)
class IdentificationData:
    """A uniformly sampled record of motor voltage and joint angle.

    Parameters
    ----------
    t_s : array_like (T,)
        Sample times, s: strictly increasing and uniform (within 1 % of the median step).
    voltage_v : array_like (T,)
        Motor voltage held from each sample to the next, V.
    angle_rad : array_like (T,)
        Joint angle at each sample, rad.
    v_max : float
        Supply voltage: samples at ``±v_max`` are saturated.

    Raises
    ------
    IdentificationError
        Non-finite values, non-monotonic time, gaps, too few samples, a constant input or a
        saturated one (nothing to identify), or a constant output.

    Examples
    --------
    >>> t = np.arange(1000) * 1e-3
    >>> d = IdentificationData(t, np.sign(np.sin(7 * t)), np.sin(t))
    >>> round(d.dt, 6), d.n_samples
    (0.001, 1000)
    """

    t_s: FloatArray
    voltage_v: FloatArray
    angle_rad: FloatArray
    v_max: float = SUPPLY_V

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("t_s", "voltage_v", "angle_rad"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            arrays[name] = a
        t, u, y = arrays["t_s"], arrays["voltage_v"], arrays["angle_rad"]
        if not (t.size == u.size == y.size):
            raise IdentificationError(
                f"columns differ in length: t {t.size}, voltage {u.size}, angle {y.size}"
            )
        if t.size < MIN_SAMPLES:
            raise IdentificationError(
                f"record too short: {t.size} samples, at least {MIN_SAMPLES} needed"
            )
        if t.size > MAX_SAMPLES:
            raise IdentificationError(
                f"record too long: {t.size:,} samples, at most {MAX_SAMPLES:,}"
            )
        for name, a in arrays.items():
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                raise IdentificationError(f"{name} is not finite at sample {int(bad[0])}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise IdentificationError(
                f"time is not strictly increasing at sample {k + 1} "
                f"({t[k]:g} s then {t[k + 1]:g} s)"
            )
        step = float(np.median(dt))
        off = np.flatnonzero(np.abs(dt - step) > 0.01 * step)
        if off.size:
            k = int(off[0])
            raise IdentificationError(
                f"time is not uniformly sampled: gap of {dt[k]:g} s after {t[k]:g} s "
                f"(the step is {step:g} s); resample the record or cut it at the gap"
            )
        if np.ptp(u) == 0:
            raise IdentificationError("the voltage is constant: nothing to identify")
        if not (math.isfinite(self.v_max) and self.v_max > 0):
            raise IdentificationError(f"v_max must be positive, got {self.v_max!r}")
        saturated = np.mean(np.abs(u) >= 0.999 * self.v_max)
        if saturated > 0.5:
            raise IdentificationError(
                f"the voltage is saturated at ±{self.v_max:g} V in {saturated:.0%} of the samples:"
                " the input does not excite the joint linearly; lower the amplitude"
            )
        if np.ptp(y) == 0:
            raise IdentificationError("the angle never changes: nothing to identify")
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def dt(self) -> float:
        """Sample period, s."""
        return float((self.t_s[-1] - self.t_s[0]) / (self.t_s.size - 1))

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.t_s.size)

    def split(self, validate: float) -> tuple[IdentificationData, IdentificationData | None]:
        """(estimation, validation) parts: the last ``validate`` share is held back."""
        if not (0.0 <= validate < 1.0):
            raise IdentificationError(f"validation share must be in [0, 1), got {validate!r}")
        if validate == 0:
            return self, None
        n_est = round(self.n_samples * (1.0 - validate))
        if n_est < MIN_SAMPLES or self.n_samples - n_est < MIN_SAMPLES // 2:
            raise IdentificationError(
                f"record of {self.n_samples} samples too short to hold back {validate:.0%} "
                "for validation"
            )
        est = IdentificationData(self.t_s[:n_est], self.voltage_v[:n_est],
                                 self.angle_rad[:n_est], self.v_max)  # fmt: skip
        return est, None if n_est == self.n_samples else IdentificationData(
            self.t_s, self.voltage_v, self.angle_rad, self.v_max
        )


def _columns(header: list[str]) -> tuple[int, int | tuple[int, int], int, bool]:
    names = [h.strip().lower() for h in header]
    if "t_s" not in names:
        raise IdentificationError(f"CSV header must name t_s, got {reprlib.repr(header)}")
    ti = names.index("t_s")
    if "voltage_v" in names:
        ui: int | tuple[int, int] = names.index("voltage_v")
    elif "duty" in names and "direction" in names:
        ui = (names.index("duty"), names.index("direction"))
    else:
        raise IdentificationError("CSV header must name voltage_v (or duty and direction)")
    if "angle_rad" in names:
        return ti, ui, names.index("angle_rad"), False
    if "angle_deg" in names:
        return ti, ui, names.index("angle_deg"), True
    raise IdentificationError("CSV header must name angle_rad or angle_deg")


def parse_identification_csv(
    text: str, *, v_max: float = SUPPLY_V, label: str = "CSV"
) -> IdentificationData:
    """A record from CSV text: header ``t_s,voltage_v,angle_rad`` (or ``angle_deg``; or
    ``duty,direction`` for the voltage: ``duty`` 0–255, ``direction`` 1 = negative).

    Blank lines and lines starting with ``#`` are skipped.  The caller reads the file: the
    numerics do no I/O (:func:`read_identification_csv` reads a file in bounded memory).
    More than :data:`MAX_SAMPLES` rows are refused as soon as the row after them is met.

    Examples
    --------
    >>> rows = "\\n".join(f"{k * 1e-3},{(-1) ** (k // 50)},{k * 1e-4}" for k in range(300))
    >>> parse_identification_csv("t_s,voltage_v,angle_rad\\n" + rows).n_samples
    300
    """
    return _parse_lines(io.StringIO(text), v_max, label)


def read_identification_csv(
    path: str | os.PathLike[str], *, v_max: float = SUPPLY_V, label: str | None = None
) -> IdentificationData:
    """A record from a CSV file, streamed: at most :data:`MAX_CSV_BYTES` and
    :data:`MAX_SAMPLES` rows are read, never the whole of a larger file.

    Raises
    ------
    IdentificationError
        A missing, empty, non-regular (``/dev/zero``), too large or non-UTF-8 file, and
        whatever :func:`parse_identification_csv` refuses.
    """
    p = Path(path)
    name = label or (p.name if len(p.name) <= 80 else p.name[:77] + "...")
    try:
        st = p.stat()
    except OSError as exc:
        raise IdentificationError(f"cannot read {name}: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        raise IdentificationError(f"{name} is not a regular file")
    if st.st_size > MAX_CSV_BYTES:
        raise IdentificationError(
            f"{name} is {st.st_size:,} bytes; an identification CSV is at most "
            f"{MAX_CSV_BYTES:,} bytes ({MAX_SAMPLES:,} samples)"
        )
    try:
        with open(p, encoding="utf-8-sig", newline="") as fh:
            return _parse_lines(fh, v_max, name)
    except UnicodeDecodeError:
        raise IdentificationError(f"{name} is not UTF-8 text") from None
    except OSError as exc:
        raise IdentificationError(f"cannot read {name}: {exc.strerror or exc}") from None


def _parse_lines(source: Iterable[str], v_max: float, label: str) -> IdentificationData:
    """Parse CSV lines one at a time (bounded memory: the floats kept, not the text)."""
    lines = (ln for ln in source if ln.strip() and not ln.lstrip().startswith("#"))
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise IdentificationError(f"{label} is empty") from None
    except csv.Error as exc:
        raise IdentificationError(f"{label}: not CSV ({exc})") from None
    ti, ui, yi, deg = _columns(header)
    width = len(header)
    t: list[float] = []
    u: list[float] = []
    y: list[float] = []
    n = 1
    try:
        for n, row in enumerate(reader, start=2):
            if len(t) >= MAX_SAMPLES:
                raise IdentificationError(
                    f"{label}: more than {MAX_SAMPLES:,} samples; at most {MAX_SAMPLES:,} are "
                    "identified from (cut the record)"
                )
            if len(row) != width:
                raise IdentificationError(f"{label} line {n}: {len(row)} cells, header has {width}")
            try:
                t.append(float(row[ti]))
                if isinstance(ui, tuple):
                    duty, direction = float(row[ui[0]]), float(row[ui[1]])
                    if not (0 <= duty <= 255) or direction not in (0.0, 1.0):
                        raise IdentificationError(
                            f"{label} line {n}: duty must be 0–255 and direction 0 or 1"
                        )
                    u.append((-1.0 if direction else 1.0) * duty / 255.0 * v_max)
                else:
                    u.append(float(row[ui]))
                y.append(float(row[yi]))
            except ValueError as exc:
                if isinstance(exc, IdentificationError):
                    raise
                raise IdentificationError(
                    f"{label} line {n}: not a number in {reprlib.repr(row)}"
                ) from None
    except csv.Error as exc:  # a NUL byte, a field over csv's size limit
        raise IdentificationError(f"{label} near line {n + 1}: not CSV ({exc})") from None
    angle = np.asarray(y)
    return IdentificationData(
        np.asarray(t), np.asarray(u), np.radians(angle) if deg else angle, v_max
    )


def as_data(t_s: ArrayLike, voltage_v: ArrayLike, angle_rad: ArrayLike) -> IdentificationData:
    """Shorthand for :class:`IdentificationData` with the default supply."""
    return IdentificationData(
        np.asarray(t_s, dtype=float), np.asarray(voltage_v, dtype=float),
        np.asarray(angle_rad, dtype=float),
    )  # fmt: skip
