"""Excitation signals for identification, and an open-loop "controller" that plays one.

The player has the same explicit-state ``step`` as every controller, so ``imrac excite`` runs
it through the real-time loop and its safety layer unchanged: range-of-motion limits, speed
limit, clamp and slew apply to an excitation as to any command.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._choices import EXCITATION_SIGNALS as EXCITATION_SIGNALS
from ._data import MAX_SAMPLES, IdentificationError

FloatArray = NDArray[np.float64]

__all__ = ["EXCITATION_SIGNALS", "ExcitationPlayer", "excitation_signal"]


def excitation_signal(
    kind: str,
    amplitude_v: float,
    duration_s: float,
    dt: float,
    rng: np.random.Generator,
    *,
    offset_v: float = 0.0,
    bit_s: float = 0.05,
    f_lo_hz: float = 0.1,
    f_hi_hz: float = 10.0,
    hold_s: tuple[float, float] = (0.2, 1.0),
) -> FloatArray:
    """Voltage samples ``offset ± amplitude`` at period ``dt``.

    ``prbs``: random ±1 levels held for ``bit_s`` (a seeded pseudo-random binary sequence);
    ``chirp``: a logarithmic sine sweep from ``f_lo_hz`` to ``f_hi_hz``; ``steps``: random
    levels in ``[-1, 1]`` held for a random time within ``hold_s``.  The first and last 5 %
    are zero so the record starts and ends at rest.

    Examples
    --------
    >>> u = excitation_signal("prbs", 0.5, 2.0, 1e-3, np.random.default_rng(0))
    >>> u.shape, sorted(set(np.round(u[100:1900], 6).tolist()))
    ((2000,), [-0.5, 0.5])
    """
    if kind not in EXCITATION_SIGNALS:
        raise IdentificationError(
            f"unknown signal {kind!r}; known: {', '.join(EXCITATION_SIGNALS)}"
        )
    for name, v in (("amplitude_v", amplitude_v), ("duration_s", duration_s), ("dt", dt)):
        if not (math.isfinite(v) and v > 0):
            raise IdentificationError(f"{name} must be positive, got {v!r}")
    if not math.isfinite(offset_v):
        raise IdentificationError(f"offset_v must be finite, got {offset_v!r}")
    if duration_s / dt > MAX_SAMPLES:
        # What identify accepts: a longer excitation could not be identified from.
        raise IdentificationError(
            f"duration {duration_s:.4g} s at {1 / dt:.4g} Hz is {duration_s / dt:.3g} samples; "
            f"at most {MAX_SAMPLES:,} (what identify accepts)"
        )
    if not (math.isfinite(bit_s) and bit_s > 0):
        raise IdentificationError(f"PRBS bit must be positive, got {bit_s!r} s")
    n = round(duration_s / dt)
    if n < 10:
        raise IdentificationError("duration shorter than ten periods")
    t = np.arange(n) * dt
    if kind == "prbs":
        per = max(1, min(n, round(bit_s / dt)))  # a bit beyond the record is one level
        bits = rng.integers(0, 2, size=n // per + 1) * 2.0 - 1.0
        x = np.repeat(bits, per)[:n]
    elif kind == "chirp":
        k = math.log(f_hi_hz / f_lo_hz) / duration_s
        phase = 2 * math.pi * f_lo_hz * (np.exp(k * t) - 1.0) / k
        x = np.sin(phase)
    else:
        x = np.empty(n)
        i = 0
        while i < n:
            hold = max(1, round(rng.uniform(*hold_s) / dt))
            x[i : i + hold] = rng.uniform(-1.0, 1.0)
            i += hold
    x = offset_v + amplitude_v * x
    edge = max(1, n // 20)
    x[:edge] = 0.0
    x[-edge:] = 0.0
    return np.asarray(x, dtype=float)


class ExcitationPlayer:
    """Plays ``voltage[k]`` on joint ``joint`` of ``n_joints``; the other joints get 0 V, or
    the output of ``hold`` (a controller over all joints, e.g. a PD at their references) so
    that they stay put instead of swinging with the excited one.

    Parameters
    ----------
    voltage : ndarray (K,)
        One sample per control period, V.
    joint : int
        Column that receives it.
    n_joints : int
    dt : float
        Control period, s.
    hold : controller, optional
        Explicit-state controller over all ``n_joints``.
    closed_loop : bool
        Add the excitation to the hold controller's output on ``joint`` too (the joint is
        excited about its reference instead of open loop); the model is then identified from
        the voltage actually applied, which this records.
    """

    def __init__(
        self,
        voltage: FloatArray,
        joint: int,
        n_joints: int,
        dt: float,
        hold: Any = None,
        closed_loop: bool = False,
    ) -> None:
        self.voltage = np.asarray(voltage, dtype=float)
        if not 0 <= joint < n_joints:
            raise IdentificationError(f"joint {joint} out of range for {n_joints} joints")
        self.joint = joint
        self.n_joints = n_joints
        self.dt = float(dt)
        self.hold = hold
        self.closed_loop = bool(closed_loop) and hold is not None

    def initial_state(self, shape: tuple[int, ...]) -> tuple[int, Any]:
        """The sample index, and the hold controller's state."""
        return 0, None if self.hold is None else self.hold.initial_state(shape)

    def step(
        self, state: tuple[int, Any], reference: Any, measurement: Any
    ) -> tuple[FloatArray, tuple[int, Any]]:
        """Next sample (0 V past the end)."""
        k, hs = state
        shape = np.shape(measurement)
        if self.hold is not None:
            u, hs = self.hold.step(hs, reference, measurement)
            u = np.array(u, dtype=float).reshape(shape)
        else:
            u = np.zeros(shape)
        e = self.voltage[k] if k < self.voltage.size else 0.0
        u[..., self.joint] = u[..., self.joint] + e if self.closed_loop else e
        return u, (k + 1, hs)
