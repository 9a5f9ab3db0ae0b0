"""The sampled two-joint reference (`Trajectory`), range-of-motion limits and shared helpers.

Conventions (those of :mod:`imrac.plants`, ``docs/derivations.md`` "Coordinates"): hip angle
``q1`` = thigh from the downward vertical, flexion (thigh forward) positive; knee angle ``q2`` =
relative flexion, positive when the shank rotates backward relative to the thigh.  Zero for both
is the upright standing leg.  Everything is in SI units (rad, rad/s, s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import check_period
from ..errors import InputError

FloatArray = NDArray[np.float64]
JointLabel = Literal["hip", "knee"]

__all__ = [
    "DEFAULT_RANGE_OF_MOTION",
    "RangeOfMotion",
    "Trajectory",
    "TrajectoryError",
    "check_range_of_motion",
]


class TrajectoryError(InputError):
    """A reference trajectory that cannot be used (bad settings, bad data, outside the limits)."""

    __module__ = "imrac.trajectories"


def _finite_pair(name: str, value: tuple[float, float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a pair (lower, upper), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise TrajectoryError(f"{name} must be finite with lower < upper, got ({lo!r}, {hi!r})")
    return lo, hi


@dataclass(frozen=True)
class RangeOfMotion:
    """Allowed joint angles ``lower <= q <= upper``, in rad, per joint.

    Parameters
    ----------
    hip_rad : (float, float)
        Hip flexion limits (extension negative, flexion positive).
    knee_rad : (float, float)
        Knee flexion limits (hyperextension negative).

    Examples
    --------
    >>> rom = RangeOfMotion.from_deg(hip_deg=(-10.0, 60.0), knee_deg=(0.0, 90.0))
    >>> round(rom.knee_rad[1], 4)
    1.5708
    >>> rom.contains("hip", 0.5)
    True
    """

    hip_rad: tuple[float, float]
    knee_rad: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "hip_rad", _finite_pair("hip_rad", self.hip_rad))
        object.__setattr__(self, "knee_rad", _finite_pair("knee_rad", self.knee_rad))

    @classmethod
    def from_deg(cls, hip_deg: tuple[float, float], knee_deg: tuple[float, float]) -> RangeOfMotion:
        """Limits given in degrees (converted to rad).

        Parameters
        ----------
        hip_deg, knee_deg : (float, float)
            Lower and upper limits in degrees.

        Returns
        -------
        RangeOfMotion
        """
        lo_h, hi_h = _finite_pair("hip_deg", hip_deg)
        lo_k, hi_k = _finite_pair("knee_deg", knee_deg)
        return cls(
            hip_rad=(math.radians(lo_h), math.radians(hi_h)),
            knee_rad=(math.radians(lo_k), math.radians(hi_k)),
        )

    def limits(self, joint: JointLabel) -> tuple[float, float]:
        """``(lower, upper)`` in rad of ``"hip"`` or ``"knee"``."""
        if joint == "hip":
            return self.hip_rad
        if joint == "knee":
            return self.knee_rad
        raise TrajectoryError(f"unknown joint {joint!r}; known: hip, knee")

    def contains(self, joint: JointLabel, angle_rad: float) -> bool:
        """Whether ``angle_rad`` lies within the joint's limits (inclusive)."""
        lo, hi = self.limits(joint)
        return lo <= angle_rad <= hi


#: Default range of motion: the mechanical stops of a typical powered hip–knee exoskeleton,
#: inside the normal human active range (AAOS: hip extension 30°, flexion 120°; knee 0–135°).
#: Hip −0.35…+1.75 rad (≈ −20°…+100°); knee −0.10…+2.10 rad (≈ −5.7°…+120°), the small negative
#: knee margin tolerating encoder-zero offset and noise around full extension.  Level walking
#: needs hip −8°…+45° and knee 0°…+62° (Schwartz 2008, all speeds), well inside.
DEFAULT_RANGE_OF_MOTION = RangeOfMotion(hip_rad=(-0.35, 1.75), knee_rad=(-0.10, 2.10))


def _readonly(name: str, value: ArrayLike) -> FloatArray:
    arr = np.array(value, dtype=np.float64, copy=True)
    if arr.ndim != 1:
        raise TrajectoryError(f"{name} must be one-dimensional, got shape {arr.shape}")
    arr.setflags(write=False)
    return arr


def _outside_message(
    joint: str, angle_rad: float, t_s: float, lo: float, hi: float, where: str = ""
) -> str:
    """``"<joint> angle A rad (D deg) at t = T s<where> is outside the range of motion …"``.

    The angle gets as many decimals (3 to 6) as needed to differ visibly from the bound.
    """
    bounds = f"[{lo:.3f}, {hi:.3f}]"
    for d in range(3, 7):
        text = f"{angle_rad:.{d}f}"
        if float(text) < round(lo, 3) or float(text) > round(hi, 3):
            break
    return (
        f"{joint} angle {text} rad ({math.degrees(angle_rad):.1f} deg) at t = {t_s:.3f} s"
        f"{where} is outside the range of motion {bounds} rad"
    )


def _first_outside(
    joint: JointLabel, time: FloatArray, angle: FloatArray, limits: RangeOfMotion
) -> str | None:
    lo, hi = limits.limits(joint)
    bad = np.flatnonzero((angle < lo) | (angle > hi))
    if bad.size == 0:
        return None
    k = int(bad[0])
    return _outside_message(joint, float(angle[k]), float(time[k]), lo, hi)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Hip and knee reference sampled at the control period.

    Sample ``k`` is at ``time[k] = k dt`` (``k = 0 … K−1``), the convention of
    :func:`imrac.sim.simulate_loop`, which runs ``K`` control periods.  Arrays are read-only.

    Parameters
    ----------
    time : ndarray (K,)
        Sample times in s, ``k dt``.
    hip_rad, knee_rad : ndarray (K,)
        Joint angles in rad (flexion positive).
    hip_vel_rad_s, knee_vel_rad_s : ndarray (K,)
        Angular velocities in rad/s: the analytic derivative of the continuous reference where
        there is one (gait spline, sine, cubic CSV interpolant), else a numerical one.
    dt : float
        Control period in s.
    description : str
        Where the reference came from (for reports).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(4) * 0.5
    >>> ref = Trajectory(t, 0.1 * t, 0.2 * t, np.full(4, 0.1), np.full(4, 0.2), dt=0.5)
    >>> ref.angles_rad.shape
    (4, 2)
    >>> ref.at(0.75).round(3).tolist()
    [0.075, 0.15]
    """

    time: FloatArray
    hip_rad: FloatArray
    knee_rad: FloatArray
    hip_vel_rad_s: FloatArray
    knee_vel_rad_s: FloatArray
    dt: float
    description: str = field(default="")

    def __post_init__(self) -> None:
        dt = check_period(self.dt, TrajectoryError)
        object.__setattr__(self, "dt", dt)
        names = ("time", "hip_rad", "knee_rad", "hip_vel_rad_s", "knee_vel_rad_s")
        arrays = {n: _readonly(n, getattr(self, n)) for n in names}
        k = arrays["time"].size
        if k == 0:
            raise TrajectoryError("a trajectory needs at least one sample")
        for n, a in arrays.items():
            if a.size != k:
                raise TrajectoryError(f"{n} has {a.size} samples, time has {k}")
            if not np.all(np.isfinite(a)):
                raise TrajectoryError(f"{n} contains NaN or inf")
            object.__setattr__(self, n, a)
        expected = np.arange(k, dtype=np.float64) * dt
        if not np.allclose(arrays["time"], expected, rtol=0.0, atol=1e-9 * max(1.0, k * dt)):
            raise TrajectoryError("time must be the uniform grid 0, dt, 2 dt, ...")

    @property
    def n_samples(self) -> int:
        """Number of samples ``K``."""
        return int(self.time.size)

    @property
    def duration_s(self) -> float:
        """``K dt``: the span of ``K`` control periods (last sample at ``duration_s − dt``)."""
        return self.n_samples * self.dt

    @property
    def angles_rad(self) -> FloatArray:
        """``(K, 2)`` array, columns hip and knee — the ``reference`` of ``simulate_loop``."""
        return np.stack([self.hip_rad, self.knee_rad], axis=-1)

    @property
    def velocities_rad_s(self) -> FloatArray:
        """``(K, 2)`` array of hip and knee angular velocities."""
        return np.stack([self.hip_vel_rad_s, self.knee_vel_rad_s], axis=-1)

    def at(self, t: ArrayLike) -> FloatArray:
        """Angles at arbitrary times, by cubic Hermite interpolation of angles and velocities.

        Parameters
        ----------
        t : array_like
            Times in s within ``[0, time[-1]]``.

        Returns
        -------
        ndarray, shape ``t.shape + (2,)``
            Hip and knee angles in rad.

        Raises
        ------
        TrajectoryError
            For a time outside the sampled span or not finite.
        """
        tt = np.asarray(t, dtype=np.float64)
        t_last = float(self.time[-1])
        tol = 1e-9 * max(1.0, t_last)
        if not np.all(np.isfinite(tt)) or np.any(tt < -tol) or np.any(tt > t_last + tol):
            raise TrajectoryError(
                f"times must lie within the sampled span [0, {t_last:.6g}] s of the trajectory"
            )
        if self.n_samples == 1:
            return np.broadcast_to(self.angles_rad[0], (*tt.shape, 2)).copy()
        tt = np.clip(tt, 0.0, t_last)
        k = np.minimum((tt / self.dt).astype(np.int64), self.n_samples - 2)
        s = (tt - self.time[k]) / self.dt
        h00 = (1 + 2 * s) * (1 - s) ** 2
        h10 = s * (1 - s) ** 2
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        out = []
        for q, v in ((self.hip_rad, self.hip_vel_rad_s), (self.knee_rad, self.knee_vel_rad_s)):
            out.append(
                h00 * q[k] + h10 * self.dt * v[k] + h01 * q[k + 1] + h11 * self.dt * v[k + 1]
            )
        return np.stack(out, axis=-1)

    def sample(self, dt: float, duration_s: float | None = None) -> Trajectory:
        """Resample at another control period (cubic Hermite, see :meth:`at`).

        Parameters
        ----------
        dt : float
            New period in s.
        duration_s : float, optional
            New duration (``K' = round(duration_s / dt)`` samples); default: as much of this
            trajectory as the new grid covers.

        Returns
        -------
        Trajectory

        Examples
        --------
        >>> from imrac.trajectories import sine_reference
        >>> sine_reference(duration_s=2.0, dt=1e-3).sample(0.01).n_samples
        200
        """
        dt = _positive("dt", dt)
        if duration_s is None:
            n = math.floor(float(self.time[-1]) / dt + 1e-6) + 1
        else:
            n = _n_samples(_positive("duration_s", duration_s), dt)
        t = np.arange(n, dtype=np.float64) * dt
        q = self.at(t)
        v = _hermite_velocity(self, t)
        return Trajectory(t, q[:, 0], q[:, 1], v[:, 0], v[:, 1], dt, self.description)

    def check_range_of_motion(self, limits: RangeOfMotion = DEFAULT_RANGE_OF_MOTION) -> None:
        """Raise :class:`TrajectoryError` at the first sample outside ``limits``.

        See :func:`check_range_of_motion`.
        """
        check_range_of_motion(self, limits)


def _hermite_velocity(traj: Trajectory, t: FloatArray) -> FloatArray:
    if traj.n_samples == 1:
        return np.broadcast_to(traj.velocities_rad_s[0], (*t.shape, 2)).copy()
    tt = np.clip(t, 0.0, float(traj.time[-1]))
    dt = traj.dt
    k = np.minimum((tt / dt).astype(np.int64), traj.n_samples - 2)
    s = (tt - traj.time[k]) / dt
    d00 = 6 * s * (s - 1) / dt
    d10 = (1 - s) * (1 - 3 * s)
    d01 = -d00
    d11 = s * (3 * s - 2)
    out = []
    for q, v in ((traj.hip_rad, traj.hip_vel_rad_s), (traj.knee_rad, traj.knee_vel_rad_s)):
        out.append(d00 * q[k] + d10 * v[k] + d01 * q[k + 1] + d11 * v[k + 1])
    return np.stack(out, axis=-1)


def check_range_of_motion(
    trajectory: Trajectory, limits: RangeOfMotion = DEFAULT_RANGE_OF_MOTION
) -> None:
    """Refuse a trajectory that leaves the range of motion.

    Parameters
    ----------
    trajectory : Trajectory
    limits : RangeOfMotion
        Default :data:`DEFAULT_RANGE_OF_MOTION`; pass a patient's own limits.

    Raises
    ------
    TrajectoryError
        Naming the joint, the angle and the time of the first sample outside the limits (hip
        checked first).

    Examples
    --------
    >>> from imrac.trajectories import sine_reference
    >>> ref = sine_reference(amplitude_rad=(0.3, 0.3), offset_rad=(0.0, 0.3), ramp_s=0.0)
    >>> tight = RangeOfMotion(hip_rad=(-0.2, 1.0), knee_rad=(0.0, 2.0))
    >>> try:
    ...     check_range_of_motion(ref, tight)
    ... except TrajectoryError as exc:
    ...     print(exc)  # doctest: +ELLIPSIS
    hip angle -0.2004 rad (-11.5 deg) at t = 1.541 s is outside the range of motion [-0.200, ...
    """
    joints: tuple[tuple[JointLabel, FloatArray], ...] = (
        ("hip", trajectory.hip_rad),
        ("knee", trajectory.knee_rad),
    )
    for joint, angle in joints:
        msg = _first_outside(joint, trajectory.time, angle, limits)
        if msg is not None:
            raise TrajectoryError(msg)


# --------------------------------------------------------------------------- shared helpers


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise TrajectoryError(f"{name} must be positive and finite, got {value!r}")
    return v


def _non_negative(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a number >= 0, got {value!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise TrajectoryError(f"{name} must be finite and >= 0, got {value!r}")
    return v


def _joint_pair(name: str, value: tuple[float, float]) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a pair (hip, knee), got {value!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise TrajectoryError(f"{name} must be finite, got ({a!r}, {b!r})")
    return a, b


def _n_samples(duration_s: float, dt: float) -> int:
    """``K = round(duration_s / dt)`` control periods; at least one."""
    if dt > duration_s * (1 + 1e-9):
        raise TrajectoryError(f"dt = {dt:g} s is longer than the duration {duration_s:g} s")
    return max(1, round(duration_s / dt))


def _ramp(t: FloatArray, ramp_s: float) -> tuple[FloatArray, FloatArray]:
    """Quintic smoothstep ``r = 10x³ − 15x⁴ + 6x⁵``, ``x = t / ramp_s`` clipped to [0, 1].

    ``r(0) = 0``, ``r(1) = 1`` and ``r'``, ``r''`` vanish at both ends, so a reference
    ``r(t) g(t)`` starts at zero angle, velocity and acceleration and joins ``g`` with continuous
    position, velocity and acceleration.  Returns ``(r, dr/dt)``; ``ramp_s = 0`` is no ramp.
    """
    if ramp_s == 0.0:
        return np.ones_like(t), np.zeros_like(t)
    x = np.clip(t / ramp_s, 0.0, 1.0)
    r = x**3 * (10.0 + x * (-15.0 + 6.0 * x))
    dr = 30.0 * x**2 * (1.0 - x) ** 2 / ramp_s
    return r, dr


def _finish(
    time: FloatArray,
    hip: tuple[FloatArray, FloatArray],
    knee: tuple[FloatArray, FloatArray],
    ramp_s: float,
    dt: float,
    limits: RangeOfMotion,
    description: str,
) -> Trajectory:
    """Apply the start-up ramp to ``(angle, velocity)`` pairs, build and check the trajectory."""
    r, dr = _ramp(time, ramp_s)
    (qh, vh), (qk, vk) = hip, knee
    traj = Trajectory(
        time=time,
        hip_rad=r * qh,
        knee_rad=r * qk,
        hip_vel_rad_s=dr * qh + r * vh,
        knee_vel_rad_s=dr * qk + r * vk,
        dt=dt,
        description=description,
    )
    check_range_of_motion(traj, limits)
    return traj
