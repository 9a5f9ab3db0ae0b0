"""The safety layer: every motor command passes through it; zero voltage is the safe state.

It sits between the controller and the device (virtual or real) and decides, every period,
the voltage that may actually be applied:

* any fault latches the output at 0 V until :meth:`SafetyLayer.reset` (a person is wearing the
  exoskeleton: after a fault nothing moves until a human clears it); every fault and warning
  is logged with its time and cause (:attr:`SafetyLayer.events`);
* faults: emergency stop (a command, a signal, or the MCU's e-stop input), a non-finite
  command or measurement, a joint beyond its hard limit (range of motion + margin) or beyond
  its soft limit (the range of motion) for longer than ``soft_limit_s``, a stale measurement
  (no fresh sample within the watchdog time: the link timeout), a joint moving faster than the
  speed limit, an adaptive gain that is not finite or leaves its bounds, and a fault reported
  by the MCU (its watchdog, over-current);
* the tiers of the range of motion: inside, nothing; beyond the soft limit, a
  ``SOFT_LIMIT`` warning and the push outward cut to 0 V; still there after ``soft_limit_s``,
  or beyond the hard limit at all, a fault;
* without a fault: the command is clamped to ``±v_max`` and its rate of change to
  ``slew_v_per_s``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..defaults import MAX_SUPPLY_V, SUPPLY_V
from ..errors import InputError
from ..trajectories import DEFAULT_RANGE_OF_MOTION, RangeOfMotion

FloatArray = NDArray[np.float64]

__all__ = [
    "SAFETY_RANGES",
    "Fault",
    "SafetyConfig",
    "SafetyDecision",
    "SafetyError",
    "SafetyEvent",
    "SafetyLayer",
    "Warning_",
]


class SafetyError(InputError):
    """A safety setting outside its physical range (refused before any device is opened)."""


SAFETY_RANGES: dict[str, tuple[float, float, str]] = {
    # name: (lowest, highest, unit). Each range is what a worn exoskeleton can use; the
    # upper ends are where a protection would no longer protect (docs/user-guide.md, §9).
    "margin_rad": (1e-3, 0.35, "rad"),  # hard limit at most 20 degrees past the range of motion
    "soft_limit_s": (1e-3, 2.0, "s"),
    "v_max": (0.1, MAX_SUPPLY_V, "V"),  # 12 V (the papers' supply) .. a 48 V driver
    "slew_v_per_s": (1.0, 1e5, "V/s"),  # 0 to 12 V in no less than 0.12 ms
    "max_speed_rad_s": (0.1, 20.0, "rad/s"),  # gait peaks near 7 rad/s (knee swing)
    "watchdog_s": (1e-3, 0.5, "s"),  # the link timeout
    "max_gain": (1e-3, 1e5, ""),
}
"""Physical range of every numeric :class:`SafetyConfig` setting: (low, high, unit)."""


class Fault(enum.IntFlag):
    """Fault bits (latched until reset)."""

    NONE = 0
    ESTOP = 1
    NON_FINITE = 2
    RANGE_OF_MOTION = 4
    STALE_MEASUREMENT = 8
    """No fresh measurement within the watchdog time (the link timeout)."""
    OVERSPEED = 16
    GAIN_BOUND = 32
    """An adaptive gain not finite or outside ``±max_gain``."""
    MCU = 64
    """The microcontroller reported a fault (its watchdog, over-current)."""
    LINK = 128
    """The link to the device is gone (closed port, reset connection)."""
    RECORDER = 256
    """The session record can no longer be written (full disk, database gone): a run whose
    record is being lost does not go on."""


class Warning_(enum.IntFlag):
    """Non-latching conditions reported with a decision."""

    NONE = 0
    SOFT_LIMIT = 1
    """A joint beyond its range of motion (outward push cut; a fault after ``soft_limit_s``)."""
    SLEW = 2
    """The command changed faster than ``slew_v_per_s`` and was rate-limited."""


@dataclass(frozen=True)
class SafetyEvent:
    """A logged fault or warning: when (s, the loop's clock), which bits, and why."""

    t_s: float
    kind: str
    """``"fault"`` or ``"warning"``."""
    flags: int
    cause: str


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety layer.

    Parameters
    ----------
    limits : RangeOfMotion
        Per-joint range of motion (hip, knee), rad.  Joints are ordered hip, knee per leg.
    margin_rad : float
        Hard limit = soft limit (the range of motion) + this margin, rad.  Beyond the hard
        limit is an immediate fault.
    soft_limit_s : float
        Longest time a joint may stay beyond its soft limit before it is a fault, s.
    v_max : float
        Voltage clamp, V (12 V: the papers' supply).
    slew_v_per_s : float
        Largest rate of change of the applied voltage, V/s (default: 0 to 12 V in 1 ms).
    max_speed_rad_s : float
        Joint speed above which the layer faults (estimated from consecutive samples).
    watchdog_s : float
        Longest allowed time without a fresh measurement (the link timeout).
    max_gain : float
        Bound on the magnitude of every adaptive gain.
    """

    limits: RangeOfMotion = DEFAULT_RANGE_OF_MOTION
    margin_rad: float = 0.05
    soft_limit_s: float = 0.25
    v_max: float = SUPPLY_V
    slew_v_per_s: float = 12_000.0
    max_speed_rad_s: float = 10.0
    watchdog_s: float = 0.05
    max_gain: float = 1_000.0

    def __post_init__(self) -> None:
        for name, (lo, hi, unit) in SAFETY_RANGES.items():
            v = getattr(self, name)
            # A value past the range does not loosen a protection: it is refused (a link
            # timeout of 1e308 s or a speed limit of 1e308 rad/s would switch it off).
            if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                shown = f"{v:.6g}" if isinstance(v, int | float) else repr(v)
                raise SafetyError(f"{name} must be in [{lo:g}, {hi:g}] {unit}, got {shown}")


@dataclass(frozen=True)
class SafetyDecision:
    """What the layer let through this period."""

    voltage: FloatArray
    faults: Fault
    limited: NDArray[np.bool_]
    """Joints whose outward command was cut at a range-of-motion limit."""
    warnings: Warning_ = Warning_.NONE

    @property
    def safe_state(self) -> bool:
        """True when the output is the safe state (all zero because of a fault)."""
        return self.faults != Fault.NONE


@dataclass
class SafetyLayer:
    """Stateful guard for ``n_joints`` joints (ordered hip, knee, hip, knee, ...).

    Examples
    --------
    >>> layer = SafetyLayer(2)
    >>> d = layer.check(0.0, [20.0, -3.0], [0.1, 0.2])
    >>> d.voltage.tolist(), d.faults == Fault.NONE
    ([12.0, -3.0], True)
    >>> layer.estop(0.001, "button")
    >>> layer.check(0.001, [1.0, 1.0], [0.1, 0.2]).voltage.tolist()
    [0.0, 0.0]
    >>> [(e.kind, e.cause) for e in layer.events]
    [('fault', 'emergency stop: button')]
    """

    n_joints: int
    config: SafetyConfig = field(default_factory=SafetyConfig)
    events: list[SafetyEvent] = field(default_factory=list, init=False)
    _latched: Fault = field(default=Fault.NONE, init=False)
    _last_t: float | None = field(default=None, init=False)
    _last_tm: float | None = field(default=None, init=False)
    _last_angle_list: list[float] | None = field(default=None, init=False)
    _warned: Warning_ = field(default=Warning_.NONE, init=False)

    def __post_init__(self) -> None:
        if self.n_joints < 1:
            raise ValueError("the safety layer guards at least one joint")
        lim = self.config.limits
        lows, highs = [], []
        for j in range(self.n_joints):
            lo, hi = lim.limits("hip" if j % 2 == 0 else "knee")
            lows.append(lo)
            highs.append(hi)
        self._lo_list: list[float] = [float(x) for x in lows]
        self._hi_list: list[float] = [float(x) for x in highs]
        self._soft_since_list: list[float | None] = [None] * self.n_joints
        self._last_v_list: list[float] = [0.0] * self.n_joints

    @property
    def faults(self) -> Fault:
        """Latched faults."""
        return self._latched

    @property
    def soft_limits_rad(self) -> tuple[FloatArray, FloatArray]:
        """(lower, upper) soft limit per joint, rad (the range of motion)."""
        return np.array(self._lo_list), np.array(self._hi_list)

    def fault(self, t: float, flags: Fault, cause: str) -> None:
        """Latch ``flags`` now, logging ``cause`` (used by the runtime for link and MCU faults)."""
        new = Fault(flags) & ~self._latched
        self._latched |= flags
        if new:
            self.events.append(SafetyEvent(float(t), "fault", int(new), cause))

    def estop(self, t: float = float("nan"), source: str = "command") -> None:
        """Emergency stop: latch the safe state now (``source``: command, signal, MCU input)."""
        self.fault(t, Fault.ESTOP, f"emergency stop: {source}")

    def reset(self) -> None:
        """Clear latched faults (a deliberate human action)."""
        self._latched = Fault.NONE
        self._last_t = None
        self._last_tm = None
        self._last_angle_list = None
        self._last_v_list = [0.0] * self.n_joints
        self._soft_since_list = [None] * self.n_joints
        self._warned = Warning_.NONE

    def _warn(self, t: float, flags: Warning_, cause: str) -> None:
        # Log a warning when it starts, not every period it lasts.
        if flags & ~self._warned:
            self.events.append(SafetyEvent(float(t), "warning", int(flags), cause))

    def check_gains(
        self, t: float, gains: dict[str, ArrayLike] | ArrayLike, names: list[str] | None = None
    ) -> Fault:
        """Fault unless every adaptive gain is finite and within ``±max_gain``.

        ``gains`` is ``{name: values}``, or a flat vector with its ``names``.
        """
        if isinstance(gains, dict):
            items = [
                (name, float(g))
                for name, value in gains.items()
                for g in np.asarray(value, dtype=float).reshape(-1).tolist()
            ]
        else:
            flat = np.asarray(gains, dtype=float).reshape(-1).tolist()
            labels = names if names is not None else [f"[{i}]" for i in range(len(flat))]
            items = list(zip(labels, flat, strict=True))
        limit = self.config.max_gain
        for name, g in items:
            if not math.isfinite(g):
                self.fault(t, Fault.GAIN_BOUND, f"adaptive gain {name} is not finite")
                break
            if abs(g) > limit:
                self.fault(t, Fault.GAIN_BOUND, f"adaptive gain {name} = {g:.4g} beyond ±{limit:g}")
                break
        return self._latched

    def check(
        self,
        t: float,
        command_v: ArrayLike,
        angle_rad: ArrayLike,
        measured_at: float | None = None,
    ) -> SafetyDecision:
        """Voltage that may be applied at time ``t`` (s) for the controller's ``command_v``.

        Parameters
        ----------
        t : float
            Time of this decision, s (monotonic; the loop's clock).
        command_v : array_like (n_joints,)
            Controller output, V.
        angle_rad : array_like (n_joints,)
            Measured joint angles, rad.
        measured_at : float, optional
            When the angles were sampled, s, on the sensor's own clock (the MCU timestamp).
            Joint speed is estimated on this clock: a late loop period reads samples
            whose host arrival times are microseconds apart but whose sampling times are
            milliseconds apart.  Default ``t``.
        """
        # Plain floats over a handful of joints: a dozen numpy calls on 4-element arrays cost
        # ~50 µs a period, this ~10 µs.
        u = np.asarray(command_v, dtype=float).reshape(-1).tolist()
        q = np.asarray(angle_rad, dtype=float).reshape(-1).tolist()
        n = self.n_joints
        if len(u) != n or len(q) != n:
            raise ValueError(f"expected {n} commands and angles")
        cfg = self.config
        lo, hi = self._lo_list, self._hi_list
        warn = Warning_.NONE
        prev_t = self._last_t
        isfinite = math.isfinite
        if not (all(map(isfinite, u)) and all(map(isfinite, q)) and isfinite(t)):
            what = (
                "time" if not isfinite(t)
                else "measurement" if not all(map(isfinite, q)) else "command"
            )  # fmt: skip
            self.fault(t, Fault.NON_FINITE, f"non-finite {what}")
        else:
            m = cfg.margin_rad
            for j in range(n):
                if q[j] < lo[j] - m or q[j] > hi[j] + m:
                    self.fault(
                        t,
                        Fault.RANGE_OF_MOTION,
                        f"joint {j} at {q[j]:.3f} rad beyond its hard limit "
                        f"[{lo[j] - m:.3f}, {hi[j] + m:.3f}]",
                    )
                    break
            since = self._soft_since_list
            first_soft = -1
            for j in range(n):
                if q[j] < lo[j] or q[j] > hi[j]:
                    if since[j] is None:
                        since[j] = t
                    if first_soft < 0:
                        first_soft = j
                else:
                    since[j] = None
            if first_soft >= 0:
                warn |= Warning_.SOFT_LIMIT
                j = first_soft
                self._warn(
                    t, Warning_.SOFT_LIMIT, f"joint {j} at {q[j]:.3f} rad beyond its soft limit"
                )
                for j in range(n):
                    sj = since[j]
                    if sj is not None and t - sj > cfg.soft_limit_s:
                        self.fault(
                            t,
                            Fault.RANGE_OF_MOTION,
                            f"joint {j} beyond its soft limit for more than {cfg.soft_limit_s:g} s",
                        )
                        break
            tm = t if measured_at is None else float(measured_at)
            if self._last_t is not None:
                gap = t - self._last_t
                if gap > cfg.watchdog_s or gap <= 0:
                    self.fault(
                        t, Fault.STALE_MEASUREMENT, f"no fresh measurement for {gap * 1e3:.1f} ms"
                    )
            last_q = self._last_angle_list
            if self._last_tm is not None and last_q is not None:
                dtm = tm - self._last_tm
                if dtm > 0:
                    for j in range(n):
                        speed = abs(q[j] - last_q[j]) / dtm
                        if speed > cfg.max_speed_rad_s:
                            self.fault(
                                t,
                                Fault.OVERSPEED,
                                f"joint {j} at {speed:.1f} rad/s beyond {cfg.max_speed_rad_s:g}",
                            )
                            break
            self._last_t = t
            if self._last_tm is None or tm > self._last_tm:
                self._last_tm = tm
                self._last_angle_list = q
        if self._latched != Fault.NONE:
            self._last_v_list = [0.0] * n
            self._warned = warn
            return SafetyDecision(np.zeros(n), self._latched, np.zeros(n, dtype=bool), warn)
        vmax = cfg.v_max
        # The first sample after a reset has no previous time: it may rise by one millisecond's
        # worth of slew from 0 V.
        gap = 1e-3 if prev_t is None or not isfinite(prev_t) else max(t - prev_t, 0.0)
        dv = cfg.slew_v_per_s * gap
        last_v = self._last_v_list
        v = []
        outward = []
        for j in range(n):
            vj = min(max(u[j], -vmax), vmax)
            # Beyond a soft limit, cut the push outward (positive voltage flexes the joint).
            out = (q[j] >= hi[j] and vj > 0) or (q[j] <= lo[j] and vj < 0)
            if out:
                vj = 0.0
            step = vj - last_v[j]
            if step > dv or step < -dv:
                warn |= Warning_.SLEW
                vj = last_v[j] + (dv if step > 0 else -dv)
            v.append(vj)
            outward.append(out)
        self._last_v_list = v
        self._warned = warn
        return SafetyDecision(np.array(v), Fault.NONE, np.array(outward), warn)

    def check_timeout(self, t: float) -> SafetyDecision:
        """Called when no measurement arrived: faults once the watchdog time has passed."""
        if self._last_t is not None and t - self._last_t > self.config.watchdog_s:
            self.fault(
                t,
                Fault.STALE_MEASUREMENT,
                f"no measurement for {(t - self._last_t) * 1e3:.1f} ms (link timeout)",
            )
        zero = np.zeros(self.n_joints)
        if self._latched == Fault.NONE:
            # Hold the last safe output while within the timeout (the MCU holds it anyway).
            return SafetyDecision(
                np.array(self._last_v_list), Fault.NONE, np.zeros(self.n_joints, dtype=bool)
            )
        return SafetyDecision(zero, self._latched, np.zeros(self.n_joints, dtype=bool))
