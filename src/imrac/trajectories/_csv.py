"""User-supplied joint trajectories from CSV: parse, validate, resample, repeat."""

from __future__ import annotations

import csv
import io
import math
import os
import reprlib
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.interpolate import CubicSpline

from ._trajectory import (
    DEFAULT_RANGE_OF_MOTION,
    FloatArray,
    JointLabel,
    RangeOfMotion,
    Trajectory,
    TrajectoryError,
    _finish,
    _n_samples,
    _non_negative,
    _outside_message,
    _positive,
)

__all__ = ["MAX_CSV_BYTES", "MAX_CSV_ROWS", "load_trajectory_csv", "read_trajectory_text"]

MAX_CSV_ROWS = 1_000_000
"""Most data rows of a trajectory CSV (1,000 s at 1 kHz, 17 min; a gait cycle is ~1 s and is
repeated).  A file with more is refused at the row after them, never parsed whole."""
MAX_CSV_BYTES = 100_000_000
"""Largest trajectory CSV text accepted (1,000,000 rows of ~30 characters fit ~3 times)."""

Interpolation = Literal["cubic", "linear"]

_EXPECTED = "t_s, hip_deg or hip_rad, knee_deg or knee_rad (in this order)"
_KNOWN = ("t_s", "hip_deg", "hip_rad", "knee_deg", "knee_rad")


def _read_source(source: str) -> tuple[str, str]:
    """``(text, label)``.  The numerics parse text only: reading a file is the caller's
    (an adapter's) business, e.g. :func:`read_trajectory_text` in the CLI."""
    if not isinstance(source, str):
        raise TrajectoryError(
            "load_trajectory_csv takes the CSV text; read the file first (read_trajectory_text)"
        )
    if len(source) > MAX_CSV_BYTES:
        raise TrajectoryError(
            f"trajectory CSV of {len(source):,} characters; at most {MAX_CSV_BYTES:,} "
            f"({MAX_CSV_ROWS:,} rows)"
        )
    return source.lstrip("\ufeff"), "trajectory CSV"


def read_trajectory_text(path: str | os.PathLike[str], flag: str = "--trajectory") -> str:
    """The text of a trajectory CSV file, reading at most :data:`MAX_CSV_BYTES` + 1 bytes.

    Raises
    ------
    TrajectoryError
        Naming ``flag``: a missing file, a folder or device (``/dev/zero`` never ends), a
        file beyond :data:`MAX_CSV_BYTES`, an empty or a non-UTF-8 file.
    """
    text = os.fspath(path)
    shown = repr(text) if len(text) <= 80 else repr(text[:77] + "...")
    p = Path(text)
    try:
        if not text or not p.exists():
            raise TrajectoryError(f"{flag} {shown} is not a readable file (no such file)")
        if not p.is_file():
            raise TrajectoryError(f"{flag} {shown} is not a readable file (not a regular file)")
        with p.open("rb") as fh:
            data = fh.read(MAX_CSV_BYTES + 1)
    except OSError as exc:
        raise TrajectoryError(f"cannot read {flag} {shown}: {exc.strerror or exc}") from None
    if len(data) > MAX_CSV_BYTES:
        raise TrajectoryError(
            f"{flag} {shown} is larger than {MAX_CSV_BYTES:,} bytes; a trajectory CSV has at "
            f"most {MAX_CSV_ROWS:,} rows"
        )
    if not data.strip():
        raise TrajectoryError(f"{flag} {shown} is empty")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TrajectoryError(f"{flag} {shown} is not UTF-8 text") from None


def _check_header(cells: list[str], label: str) -> tuple[bool, bool]:
    """Validate the header; return whether hip and knee are in degrees."""
    names = [c.strip().lower() for c in cells]
    unknown = [c for c in names if c not in _KNOWN]
    problem = ""
    if unknown:
        problem = f"unknown column(s) {', '.join(reprlib.repr(c) for c in unknown[:3])}"
    elif len(names) != 3:
        problem = f"{len(names)} columns"
    elif names[0] != "t_s" or not names[1].startswith("hip") or not names[2].startswith("knee"):
        problem = "columns in the wrong order"
    if not problem and len(names) == 3:
        return names[1] == "hip_deg", names[2] == "knee_deg"
    if not problem:
        problem = "missing columns"
    missing = [
        want
        for want, options in (
            ("t_s", ("t_s",)),
            ("hip_deg or hip_rad", ("hip_deg", "hip_rad")),
            ("knee_deg or knee_rad", ("knee_deg", "knee_rad")),
        )
        if not any(o in names for o in options)
    ]
    if missing:
        problem += f"; missing {', '.join(missing)}"
    raise TrajectoryError(
        f"{label}: header must name the columns {_EXPECTED}; got "
        f"{reprlib.repr(', '.join(cells))} ({problem})"
    )


def _cells(line: str, i: int, label: str) -> list[str]:
    try:
        return next(csv.reader([line.rstrip("\r\n")]))
    except (csv.Error, StopIteration):  # a NUL byte, a field over csv's size limit
        raise TrajectoryError(f"{label}, line {i}: not a CSV row") from None


def _parse(text: str, label: str) -> tuple[FloatArray, FloatArray, list[int], tuple[str, ...]]:
    """``(time, angles (N, 2) in file units, line numbers, column names)``."""
    # Lazily, line by line: a file beyond MAX_CSV_ROWS is refused at the row after them,
    # without a list of every line first.
    lines = (
        (i, line)
        for i, line in enumerate(io.StringIO(text), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    )
    first = next(lines, None)
    if first is None:
        raise TrajectoryError(f"{label} is empty; expected a header row {_EXPECTED}")
    header = _cells(first[1], first[0], label)
    hip_deg, knee_deg = _check_header(header, label)
    names = ("t_s", "hip_deg" if hip_deg else "hip_rad", "knee_deg" if knee_deg else "knee_rad")
    values: list[list[float]] = []
    line_numbers: list[int] = []
    for i, line in lines:
        if len(values) >= MAX_CSV_ROWS:
            raise TrajectoryError(
                f"{label}: more than {MAX_CSV_ROWS:,} rows (line {i}); at most {MAX_CSV_ROWS:,}"
            )
        cells = _cells(line, i, label)
        if len(cells) != 3:
            raise TrajectoryError(
                f"{label}, line {i}: {len(cells)} values, expected 3 ({_EXPECTED})"
            )
        row = []
        for name, cell in zip(names, cells, strict=True):
            try:
                row.append(float(cell))
            except ValueError:
                raise TrajectoryError(
                    f"{label}, line {i}: {name} value {reprlib.repr(cell.strip())} is not a number"
                ) from None
        t = row[0]
        if not math.isfinite(t):
            raise TrajectoryError(f"{label}, line {i}: t_s is {t!r}; times must be finite")
        for name, v in zip(names[1:], row[1:], strict=True):
            if not math.isfinite(v):
                what = "NaN" if math.isnan(v) else repr(v)
                raise TrajectoryError(f"{label}, line {i}: {name} is {what} at t = {t:.3f} s")
        if values and t <= values[-1][0]:
            raise TrajectoryError(
                f"{label}, line {i}: time t_s = {t:.6g} s does not increase (previous row "
                f"{values[-1][0]:.6g} s); times must increase strictly"
            )
        values.append(row)
        line_numbers.append(i)
    if len(values) < 2:
        raise TrajectoryError(f"{label}: needs at least two data rows, got {len(values)}")
    data = np.array(values, dtype=np.float64)
    angles = data[:, 1:].copy()
    if hip_deg:
        angles[:, 0] = np.deg2rad(angles[:, 0])
    if knee_deg:
        angles[:, 1] = np.deg2rad(angles[:, 1])
    return data[:, 0], angles, line_numbers, names


def load_trajectory_csv(
    source: str,
    dt: float = 1e-3,
    duration_s: float | None = None,
    *,
    limits: RangeOfMotion = DEFAULT_RANGE_OF_MOTION,
    interpolation: Interpolation = "cubic",
    repeat: bool = True,
    wrap_tolerance_rad: float = 0.02,
    ramp_s: float = 0.0,
) -> Trajectory:
    """Read a hip/knee trajectory from CSV, validate it and resample it at the control period.

    The CSV has a header row naming its three columns — ``t_s``, then ``hip_deg`` or
    ``hip_rad``, then ``knee_deg`` or ``knee_rad`` — and one row per sample.  Blank lines and
    lines starting with ``#`` are ignored.  Times are in s, strictly increasing, and taken
    relative to the first row (the output starts at ``t = 0`` with the first row).

    Parameters
    ----------
    source : str
        The CSV text (read the file in the caller: the numerics do no I/O).
    dt : float
        Control period in s (default 1 ms).
    duration_s : float, optional
        Output length, ``K = round(duration_s / dt)`` samples; default: the file's own span
        (samples ``0 … span``).  If longer than the file, the file is repeated (see
        ``repeat``).
    limits : RangeOfMotion
        Joint limits; default :data:`DEFAULT_RANGE_OF_MOTION`.  Both the file's rows and the
        resampled output are checked.
    interpolation : {"cubic", "linear"}
        Resampling: a cubic spline (default; continuous velocity, periodic when repeated) or
        linear interpolation (never leaves the range of the data; velocity by finite
        differences).
    repeat : bool
        Repeat the file when ``duration_s`` exceeds its span (default True); if False, a
        too-short file is an error.  When repeated, the file is one cycle of period
        ``t_last − t_first``: its last row is the first row of the next cycle, so the two must
        agree within ``wrap_tolerance_rad`` (the first row's value is then used for both, and
        the output has no jump at the repeat).
    wrap_tolerance_rad : float
        Largest accepted difference between last and first row of a repeated file (default
        0.02 rad ≈ 1.1°).
    ramp_s : float
        Optional start-up ramp from standing in s (default 0: the file is used as it is).

    Returns
    -------
    Trajectory

    Raises
    ------
    TrajectoryError
        Unreadable file; missing, unknown or misordered header columns; a row with the wrong
        number of values or a non-number; NaN or infinite values; times not strictly
        increasing; fewer than two rows; an angle outside ``limits`` (the message names the
        joint, the angle and the time); a file too short without ``repeat`` or that does not
        close its cycle; bad ``dt``, ``duration_s`` or ``interpolation``.

    Examples
    --------
    >>> text = "t_s,hip_deg,knee_deg\\n0,0,0\\n1,10,20\\n2,0,0\\n"
    >>> ref = load_trajectory_csv(text, dt=0.5, duration_s=4.0, interpolation="linear")
    >>> ref.time.tolist()
    [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
    >>> [round(float(x), 1) for x in np.rad2deg(ref.knee_rad)]
    [0.0, 10.0, 20.0, 10.0, 0.0, 10.0, 20.0, 10.0]
    >>> load_trajectory_csv("t_s,hip_rad,knee_rad\\n0,0,0\\n1,0.1,2.5\\n")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    imrac.trajectories.TrajectoryError: knee angle 2.500 rad (143.2 deg) at t = 1.000 s (line 3) ...
    """
    step = _positive("dt", dt)
    ramp = _non_negative("ramp_s", ramp_s)
    tol = _non_negative("wrap_tolerance_rad", wrap_tolerance_rad)
    if interpolation not in ("cubic", "linear"):
        raise TrajectoryError(f"interpolation must be 'cubic' or 'linear', got {interpolation!r}")
    text, label = _read_source(source)
    t_raw, q, line_numbers, _ = _parse(text, label)

    joints: tuple[JointLabel, JointLabel] = ("hip", "knee")
    for j, joint in enumerate(joints):
        lo, hi = limits.limits(joint)
        bad = np.flatnonzero((q[:, j] < lo) | (q[:, j] > hi))
        if bad.size:
            k = int(bad[0])
            where = f" (line {line_numbers[k]})"
            raise TrajectoryError(_outside_message(joint, float(q[k, j]), t_raw[k], lo, hi, where))

    tau = t_raw - t_raw[0]
    span = float(tau[-1])
    if duration_s is None:
        n = math.floor(span / step + 1e-6) + 1
    else:
        n = _n_samples(_positive("duration_s", duration_s), step)
    t = np.arange(n, dtype=np.float64) * step
    needs_repeat = float(t[-1]) > span * (1 + 1e-9)
    if needs_repeat and not repeat:
        raise TrajectoryError(
            f"{label} covers {span:.3f} s, shorter than the requested {n * step:.3f} s "
            "(allow repetition or shorten the duration)"
        )
    if needs_repeat:
        for j, joint in enumerate(joints):
            jump = float(q[-1, j] - q[0, j])
            if abs(jump) > tol:
                raise TrajectoryError(
                    f"{label} cannot be repeated: the {joint} angle of the last row "
                    f"(t = {t_raw[-1]:.3f} s) differs from the first row by {jump:.3f} rad "
                    f"(tolerance {tol:.3f} rad); end the file with the first row's angles "
                    "(one closed cycle)"
                )
        q[-1] = q[0]
        t_eval = np.mod(t, span)
    else:
        t_eval = np.minimum(t, span)

    pairs: list[tuple[FloatArray, FloatArray]] = []
    for j in range(2):
        if interpolation == "cubic" and tau.size > 2:
            bc = "periodic" if needs_repeat else "not-a-knot"
            spline = CubicSpline(tau, q[:, j], bc_type=bc)
            angle = np.asarray(spline(t_eval), dtype=np.float64)
            vel = np.asarray(spline(t_eval, 1), dtype=np.float64)
        else:
            # linear, or a cubic through two rows (which is the same straight line)
            angle = np.interp(t_eval, tau, q[:, j])
            vel = np.gradient(angle, step) if n > 1 else np.zeros(n)
        pairs.append((angle, vel))
    mode = f"{interpolation}, repeated every {span:g} s" if needs_repeat else interpolation
    description = f"{label}, {tau.size} rows over {span:g} s ({mode})"
    return _finish(t, pairs[0], pairs[1], ramp, step, limits, description)
