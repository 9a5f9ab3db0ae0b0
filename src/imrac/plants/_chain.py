"""Actuator and sensor chain between the controller and the joint.

Each stage is optional: voltage saturation, 8-bit PWM with a direction bit (what the
papers' Arduino Mega receives: duty 0-255, direction 0 = positive, 1 = negative),
encoder quantisation, Gaussian measurement noise and a transport delay in samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..defaults import SUPPLY_V
from ._joint import PlantError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "ActuatorChain",
    "SensorChain",
    "SensorState",
    "pwm_to_voltage",
    "voltage_to_pwm",
]


def voltage_to_pwm(
    voltage: ArrayLike, v_max: float = SUPPLY_V, bits: int = 8
) -> tuple[IntArray, IntArray]:
    """Motor voltage -> (duty, direction) as the motor driver takes them.

    Parameters
    ----------
    voltage : array_like
        Commanded voltage in V (saturated to ``[-v_max, v_max]`` first).
    v_max : float
        Supply voltage in V that a full duty delivers (12 V on the papers' exoskeleton).
    bits : int
        PWM resolution; 8 bits gives duty 0..255.

    Returns
    -------
    duty : ndarray of int
        ``round(|v| / v_max * (2**bits - 1))``.
    direction : ndarray of int
        0 when the voltage is positive (or zero), 1 when negative.

    Examples
    --------
    >>> voltage_to_pwm([-6.0, 12.0, 0.0])
    (array([128, 255,   0]), array([1, 0, 0]))
    """
    full = (1 << bits) - 1
    v = np.clip(np.asarray(voltage, dtype=float), -v_max, v_max)
    duty = np.rint(np.abs(v) / v_max * full).astype(np.int64)
    direction = (v < 0.0).astype(np.int64)
    return duty, direction


def pwm_to_voltage(
    duty: IntArray | int, direction: IntArray | int, v_max: float = SUPPLY_V, bits: int = 8
) -> FloatArray:
    """(duty, direction) -> average motor voltage in V (inverse of :func:`voltage_to_pwm`)."""
    full = (1 << bits) - 1
    d = np.asarray(duty, dtype=float) / full * v_max
    return np.where(np.asarray(direction) != 0, -d, d)


MAX_COUNTS_PER_REV = 2**24
"""Finest encoder accepted (24 bits per revolution; the exoskeleton's has 13)."""
MAX_NOISE_STD_RAD = 1.0
"""Largest measurement-noise standard deviation accepted, rad."""


@dataclass(frozen=True)
class ActuatorChain:
    """Controller output -> voltage actually applied to the motor.

    Parameters
    ----------
    v_max : float or None
        Saturation limit in V (``None``: no saturation).  Default 12 V.
    pwm_bits : int or None
        PWM resolution (``None``: continuous voltage).  Requires ``v_max``.
    """

    v_max: float | None = SUPPLY_V
    pwm_bits: int | None = 8

    def __post_init__(self) -> None:
        if self.v_max is not None and not (np.isfinite(self.v_max) and self.v_max > 0):
            raise PlantError(f"v_max must be a positive voltage, got {self.v_max!r}")
        if self.pwm_bits is not None:
            if self.v_max is None:
                raise PlantError("PWM quantisation needs a supply voltage v_max")
            if not 1 <= self.pwm_bits <= 16:
                raise PlantError(f"pwm_bits must be between 1 and 16, got {self.pwm_bits}")

    @classmethod
    def ideal(cls) -> ActuatorChain:
        """No saturation, no quantisation: the ideal actuator of the papers' equations."""
        return cls(v_max=None, pwm_bits=None)

    def apply(self, u: FloatArray) -> FloatArray:
        """Voltage that reaches the motor for command ``u`` (V)."""
        if self.v_max is None:
            return np.asarray(u, dtype=float)
        if self.pwm_bits is None:
            return np.clip(u, -self.v_max, self.v_max)
        duty, direction = voltage_to_pwm(u, self.v_max, self.pwm_bits)
        return pwm_to_voltage(duty, direction, self.v_max, self.pwm_bits)


@dataclass(frozen=True)
class SensorState:
    """Delay line of past true angles (oldest first); shape (delay, *joint_shape)."""

    buffer: FloatArray


@dataclass(frozen=True)
class SensorChain:
    """True joint angle -> what the controller reads.

    Parameters
    ----------
    counts_per_rev : int or None
        Encoder resolution at the joint (after quadrature decoding); ``None``: exact angle.
        The reading is ``floor(theta / q) * q`` with ``q = 2 pi / counts_per_rev``, as an
        up/down counter started at zero reports it.
    noise_std_rad : float
        Standard deviation of additive Gaussian measurement noise in rad.
    delay_samples : int
        Transport delay between the joint and the controller, in control periods.
    """

    counts_per_rev: int | None = None
    noise_std_rad: float = 0.0
    delay_samples: int = 0

    def __post_init__(self) -> None:
        if self.counts_per_rev is not None and self.counts_per_rev <= 0:
            raise PlantError(f"counts_per_rev must be positive, got {self.counts_per_rev}")
        if self.counts_per_rev is not None and self.counts_per_rev > MAX_COUNTS_PER_REV:
            raise PlantError(
                f"counts_per_rev must be at most {MAX_COUNTS_PER_REV:,} (a 24-bit encoder), "
                f"got {self.counts_per_rev:.3g}"
            )
        if not (np.isfinite(self.noise_std_rad) and self.noise_std_rad >= 0):
            raise PlantError(f"noise_std_rad must be >= 0, got {self.noise_std_rad!r}")
        if self.noise_std_rad > MAX_NOISE_STD_RAD:
            # A standard deviation of a radian already hides the whole range of motion.
            raise PlantError(
                f"noise_std_rad must be at most {MAX_NOISE_STD_RAD:g} rad, "
                f"got {self.noise_std_rad:g}"
            )
        if self.delay_samples < 0:
            raise PlantError(f"delay_samples must be >= 0, got {self.delay_samples}")

    @property
    def needs_rng(self) -> bool:
        """True when the chain draws random numbers (noise enabled)."""
        return self.noise_std_rad > 0.0

    def initial_state(self, angles: FloatArray) -> SensorState:
        """Delay line filled with the initial angles (the joint was at rest before t = 0)."""
        a = np.asarray(angles, dtype=float)
        return SensorState(np.repeat(a[None, ...], self.delay_samples, axis=0))

    def quantise(self, theta: FloatArray) -> FloatArray:
        """Encoder quantisation alone."""
        if self.counts_per_rev is None:
            return theta
        q = 2.0 * np.pi / self.counts_per_rev
        return np.floor(theta / q) * q

    def measure(
        self,
        state: SensorState,
        theta: FloatArray,
        rng: np.random.Generator | None = None,
    ) -> tuple[FloatArray, SensorState]:
        """One sample of the measured angle and the advanced delay line."""
        theta = np.asarray(theta, dtype=float)
        if self.delay_samples:
            seen = state.buffer[0]
            state = SensorState(np.concatenate([state.buffer[1:], theta[None, ...]], axis=0))
        else:
            seen = theta
        y = self.quantise(seen)
        if self.noise_std_rad > 0.0:
            if rng is None:
                raise PlantError("measurement noise needs a numpy.random.Generator (seed)")
            y = y + rng.normal(0.0, self.noise_std_rad, size=y.shape)
        return y, state
