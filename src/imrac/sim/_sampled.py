"""View (b): the sampled-data loop the hardware runs.

Exact ZOH plant (or the nonlinear leg through its stepper), discrete controller with its
filters, actuator chain (saturation, PWM) and sensor chain (encoder, noise, delay).  The
same controller ``step`` is what the real-time loop calls.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .._checks import check_period
from ..control._pid import StatefulController
from ..metrics._tracking import TrackingMetrics, tracking_metrics
from ..plants._batch import PlantBatch, as_plant_batch
from ..plants._chain import ActuatorChain, SensorChain
from ._closed_loop import SimulationError
from ._lti import zoh

if TYPE_CHECKING:  # pragma: no cover
    import pandas

FloatArray = NDArray[np.float64]

# |angle| beyond this (rad) in a simulation means the loop diverged (no joint turns 10 rad).
DIVERGED_RAD = 10.0

__all__ = ["LinearJoints", "LoopRecord", "PlantStepper", "ZOHPlant", "simulate_loop"]


@runtime_checkable
class PlantStepper(Protocol):
    """A plant advanced one control period at a time (linear ZOH or nonlinear leg)."""

    n_joints: int
    dt: float

    def initial_state(self, batch: int, angles: FloatArray | None = None) -> FloatArray:
        """State at rest at ``angles`` (rad, shape (batch, n_joints)); zero when None."""
        ...

    def step(self, x: FloatArray, u: FloatArray, torque: FloatArray | None = None) -> FloatArray:
        """Advance one period with voltage ``u`` (V) and external torque held constant."""
        ...

    def output(self, x: FloatArray) -> FloatArray:
        """Joint angles in rad, shape (batch, n_joints)."""
        ...


class ZOHPlant:
    """Exact zero-order-hold discretisation of a batch of joint models (one joint each).

    Parameters
    ----------
    plants : plant or batch
        Anything :func:`imrac.plants.as_plant_batch` takes.
    dt : float
        Control period in s.
    torque_num : array_like (N, 2) or (2,), optional
        Numerator ``[c1, c0]`` of the torque-to-angle channel
        ``theta = (b U + (c1 s + c0) tau) / a(s)`` in the plant's own scaling.  For a DC-motor
        joint ``[c1, c0] = [L, R] * (b / (N Km))``; see
        :func:`imrac.plants.torque_channel`.  Without it, torque disturbances are refused.
    """

    n_joints = 1

    def __init__(self, plants: object, dt: float, torque_num: FloatArray | None = None) -> None:
        dt = check_period(dt, SimulationError)
        self.plants: PlantBatch = as_plant_batch(plants)
        self.dt = float(dt)
        A, B, _ = self.plants.state_space()
        n = self.plants.size
        if torque_num is None:
            Bfull = B[..., None]
            self.has_torque = False
        else:
            c = np.broadcast_to(np.asarray(torque_num, dtype=float), (n, 2))
            a1, a2 = self.plants.den[:, 0], self.plants.den[:, 1]
            # State [theta, theta', theta'' - (c1/a1) tau] absorbs the derivative of tau.
            Bt = np.zeros((n, 3))
            Bt[:, 1] = c[:, 0] / a1
            Bt[:, 2] = (c[:, 1] - a2 * c[:, 0] / a1) / a1
            Bfull = np.stack([B, Bt], axis=-1)
            self.has_torque = True
        self.Ad, Bd = zoh(A, Bfull, self.dt)
        self.Bu = Bd[..., 0]
        self.Bt = Bd[..., 1] if self.has_torque else None

    @property
    def size(self) -> int:
        """Number of plants."""
        return self.plants.size

    def initial_state(self, batch: int, angles: FloatArray | None = None) -> FloatArray:
        """Rest state ``[theta0, 0, 0]``.  A non-zero rest angle needs a holding voltage
        ``a4 theta0 / b``; the linear model is about the hanging posture, so use angles
        relative to it."""
        x = np.zeros((batch, 3))
        if angles is not None:
            x[:, 0] = np.asarray(angles, dtype=float).reshape(batch, -1)[:, 0]
        return x

    def step(self, x: FloatArray, u: FloatArray, torque: FloatArray | None = None) -> FloatArray:
        """``x+ = Ad x + Bu u (+ Bt tau)``; ``u`` shape (batch, 1)."""
        return self.advance(x, u[:, 0], None if torque is None else torque[:, 0])

    def advance(self, x: FloatArray, u: FloatArray, torque: FloatArray | None = None) -> FloatArray:
        """The ZOH update on states ``x`` (..., 3) whose leading axes broadcast with the
        plant batch, inputs ``u`` and ``torque`` shaped like ``x[..., 0]``."""
        xn = np.einsum("...ij,...j->...i", self.Ad, x) + self.Bu * u[..., None]
        if torque is not None:
            if self.Bt is None:
                raise ValueError(
                    "this linear plant has no torque channel; give torque_num "
                    "(see imrac.plants.torque_channel) or use the nonlinear leg"
                )
            xn = xn + self.Bt * torque[..., None]
        return np.asarray(xn)

    def output(self, x: FloatArray) -> FloatArray:
        """Joint angle (first state), shape (batch, 1)."""
        return x[:, :1]


class LinearJoints:
    """Several joints, each its own exact ZOH joint model (e.g. hip and knee, linear truth).

    State shape (batch, n_joints * 3); joint ``j`` uses ``plants[j]``; every batch member
    sees the same joint models.

    Parameters
    ----------
    plants : sequence of plants
        One joint model per joint (anything :func:`imrac.plants.as_joint_model` takes).
    dt : float
        Control period in s.
    torque_num : array_like (n_joints, 2), optional
        Torque channel per joint, as in :class:`ZOHPlant`.
    """

    def __init__(
        self, plants: Sequence[object], dt: float, torque_num: FloatArray | None = None
    ) -> None:
        self._zoh = ZOHPlant(list(plants), dt, torque_num=torque_num)
        self.n_joints = self._zoh.size
        self.dt = self._zoh.dt

    def initial_state(self, batch: int, angles: FloatArray | None = None) -> FloatArray:
        """Rest state with joint angles ``angles`` (batch, n_joints), zero when None."""
        x = np.zeros((batch, self.n_joints, 3))
        if angles is not None:
            x[:, :, 0] = np.broadcast_to(np.asarray(angles, dtype=float), (batch, self.n_joints))
        return x.reshape(batch, -1)

    def step(self, x: FloatArray, u: FloatArray, torque: FloatArray | None = None) -> FloatArray:
        """Advance every joint one period."""
        z = x.reshape(x.shape[0], self.n_joints, 3)
        zn = self._zoh.advance(z, u, torque)
        return zn.reshape(x.shape[0], -1)

    def output(self, x: FloatArray) -> FloatArray:
        """Joint angles (batch, n_joints)."""
        return x.reshape(x.shape[0], self.n_joints, 3)[:, :, 0]


@dataclass(frozen=True)
class LoopRecord:
    """Everything the sampled loop saw, sample by sample.

    All signal arrays have shape (K, batch, n_joints): sample ``k`` is at ``time[k]``; the
    command ``u[k]`` is computed from ``measured[k]`` and held on ``[t_k, t_k+1)``.
    """

    time: FloatArray
    reference: FloatArray
    angle: FloatArray
    measured: FloatArray
    command: FloatArray
    voltage: FloatArray
    signals: dict[str, FloatArray] = field(default_factory=dict)

    @property
    def error(self) -> FloatArray:
        """Tracking error ``reference - angle`` (true angle, not the measurement), rad."""
        return self.reference - self.angle

    def diverged(self, limit_rad: float = DIVERGED_RAD) -> NDArray[np.bool_]:
        """(batch, n_joints): the angle left ``[-limit_rad, limit_rad]`` or became non-finite.

        A joint of a leg cannot turn more than a fraction of a revolution; a simulated
        angle beyond ``limit_rad`` (default 10 rad) means the loop went unstable.
        """
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(self.angle) | (np.abs(self.angle) > limit_rad)
        return np.asarray(np.any(bad, axis=0))

    def tracking(self, *, start_s: float = 0.0) -> TrackingMetrics:
        """ME, AE, RMS of the tracking error per (batch, joint), from ``start_s`` on.

        Diverged joints (:meth:`diverged`) get ``stable = False`` and NaN statistics.
        """
        keep = self.time >= start_s
        return tracking_metrics(np.moveaxis(self.error[keep], 0, -1), stable=~self.diverged())

    def to_pandas(self, index: int = 0) -> pandas.DataFrame:
        """Wide table of batch member ``index``: time_s, then per joint j
        ``ref_rad_j, angle_rad_j, measured_rad_j, command_v_j, voltage_v_j``."""
        import pandas as pd

        data: dict[str, FloatArray] = {"time_s": self.time}
        for j in range(self.angle.shape[-1]):
            data[f"ref_rad_{j}"] = self.reference[:, index, j]
            data[f"angle_rad_{j}"] = self.angle[:, index, j]
            data[f"measured_rad_{j}"] = self.measured[:, index, j]
            data[f"command_v_{j}"] = self.command[:, index, j]
            data[f"voltage_v_{j}"] = self.voltage[:, index, j]
        return pd.DataFrame(data)


def simulate_loop(
    plant: PlantStepper,
    controller: StatefulController,
    reference: FloatArray,
    *,
    batch: int | None = None,
    actuator: ActuatorChain | None = None,
    sensor: SensorChain | None = None,
    torque: FloatArray | None = None,
    rng: np.random.Generator | None = None,
    initial_angles: FloatArray | None = None,
    compiled: bool | None = None,
) -> LoopRecord:
    """Run the sampled-data closed loop for ``K = len(reference)`` control periods.

    Parameters
    ----------
    plant : PlantStepper
        :class:`ZOHPlant` or the nonlinear leg's stepper; its ``dt`` is the control period.
    controller : StatefulController
        Anything with ``initial_state`` and ``step`` (PD, PID, the adaptive laws).  Gains
        broadcast against (batch, n_joints).
    reference : ndarray (K,), (K, n_joints) or (K, batch, n_joints)
        Desired joint angles in rad.
    batch : int, optional
        Batch size (default: the plant's size, or 1).
    actuator, sensor : chains
        Default: 12 V saturation with 8-bit PWM; ideal sensor.
    torque : ndarray, optional
        External joint torque in N m, broadcast like ``reference``.
    rng : numpy.random.Generator, optional
        Required when the sensor adds noise.
    initial_angles : ndarray (batch, n_joints), optional
    compiled : bool, optional
        ``None`` (default): run the compiled loop (:mod:`imrac.sim._compiled`) when every
        component supports it (standard plant, chains and controllers with compiled kernels),
        else the Python loop.  ``False``: always the Python loop.  ``True``:
        the compiled loop or an error.  Both run the same kernels and give the same record.

    Returns
    -------
    LoopRecord
    """
    if abs(getattr(controller, "dt", plant.dt) - plant.dt) > 1e-12:
        raise ValueError(
            f"controller period {controller.dt} s differs from plant period {plant.dt} s"
        )
    nb = batch if batch is not None else int(getattr(plant, "size", 1))
    nj = plant.n_joints
    shape = (nb, nj)
    ref = np.asarray(reference, dtype=float)
    if ref.ndim == 1:
        ref = ref[:, None, None]
    elif ref.ndim == 2:
        ref = ref[:, None, :]
    ref = np.broadcast_to(ref, (ref.shape[0], *shape))
    K = ref.shape[0]
    tq = None
    if torque is not None:
        tq = np.asarray(torque, dtype=float)
        if tq.ndim == 1:
            tq = tq[:, None, None]
        elif tq.ndim == 2:
            tq = tq[:, None, :]
        tq = np.broadcast_to(tq, ref.shape)
    act = actuator if actuator is not None else ActuatorChain()
    sen = sensor if sensor is not None else SensorChain()
    if sen.needs_rng and rng is None:
        raise ValueError("sensor noise needs rng=numpy.random.default_rng(seed)")

    if compiled is not False:
        from ._compiled import compiled_loop

        fast = compiled_loop(
            plant, controller, np.ascontiguousarray(ref, dtype=np.float64), actuator=act,
            sensor=sen, torque=None if tq is None else np.ascontiguousarray(tq), rng=rng,
            initial_angles=initial_angles,
        )  # fmt: skip
        if fast is not None:
            return LoopRecord(
                time=np.arange(K, dtype=np.float64) * plant.dt,
                reference=np.array(ref),
                **fast,
            )
    if compiled:
        raise ValueError("these components have no compiled loop; use compiled=None or False")
    x = plant.initial_state(nb, initial_angles)
    s_state = sen.initial_state(plant.output(x))
    c_state = controller.initial_state(shape)
    out_angle = np.empty(ref.shape)
    out_meas = np.empty(ref.shape)
    out_cmd = np.empty(ref.shape)
    out_v = np.empty(ref.shape)
    probe = getattr(controller, "probe", None)
    signals: dict[str, FloatArray] = {}
    for k in range(K):
        theta = plant.output(x)
        y, s_state = sen.measure(s_state, theta, rng)
        u, c_state = controller.step(c_state, ref[k], y)
        v = act.apply(np.broadcast_to(u, shape))
        out_angle[k] = theta
        out_meas[k] = y
        out_cmd[k] = u
        out_v[k] = v
        if probe is not None:
            for name, value in probe(c_state).items():
                if name not in signals:
                    signals[name] = np.full(ref.shape, np.nan)
                signals[name][k] = value
        x = plant.step(x, v, None if tq is None else tq[k])
    return LoopRecord(
        time=np.arange(K, dtype=np.float64) * plant.dt,
        reference=np.array(ref),
        angle=out_angle,
        measured=out_meas,
        command=out_cmd,
        voltage=out_v,
        signals=signals,
    )
