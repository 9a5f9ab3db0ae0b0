"""Nonlinear two-link leg driven by two geared DC motors, and the 4-DoF exoskeleton.

Coordinates (sagittal plane, trunk fixed):

* ``q1`` -- hip: thigh angle from the downward vertical, flexion (thigh forward) positive;
* ``q2`` -- knee: relative flexion, positive when the shank rotates backward relative to
  the thigh, so the absolute shank angle is ``phi2 = q1 - q2``.

With absolute angles ``phi = T q``, ``T = [[1, 0], [1, -1]]``, the Lagrangian of the two
links gives (``h = m2 l1 d2``, ``s = sin(phi1 - phi2) = sin q2``, ``c = cos q2``)::

    M_phi = [[I1 + m1 d1^2 + m2 l1^2, h c], [h c, I2 + m2 d2^2]]
    V_phi = [h s dphi2^2, -h s dphi1^2]
    G_phi = [g (m1 d1 + m2 l1) sin phi1, g m2 d2 sin phi2]

and, because ``T`` is constant, in joint coordinates ``M_q = T' M_phi T``,
``V_q = T' V_phi``, ``G_q = T' G_phi``.  Each motor adds ``N^2 Jm`` on the diagonal of
``M_q`` (the rotor's own absolute rotation with the thigh, an ``O(N)`` term, is neglected as
usual for highly geared joints), viscous friction ``N^2 Bm`` and the armature ODE
``L di/dt = U - R i - N Kb dq/dt``; the joint torque is ``N Km i``.  External
(human-robot interaction) torques are generalised forces on ``q``.

State per leg: ``[q1, q2, dq1, dq2, i1, i2]`` (rad, rad/s, A).  Everything is batched over
the first axis; the 2x2 mass matrix is inverted in closed form.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .._checks import check_period
from ._joint import FloatArray, JointModel, PlantError, as_joint_model
from ._leg_kernel import leg_rhs, leg_rk4
from ._physical import (
    STANDARD_GRAVITY,
    JointName,
    LinkParams,
    MotorParams,
    default_links,
    joint_model_from_physical,
    physical_from_joint_model,
)

__all__ = [
    "PHYSICAL_PARAMETERS",
    "RK4_STEP_RATE",
    "Exoskeleton",
    "ExoskeletonStepper",
    "LegModel",
    "LegParams",
    "LegStepper",
    "LockMode",
    "body_models",
    "scale_leg",
    "virtual_leg",
]

LockMode = Literal["none", "hip", "knee"]

#: Target for ``h * rho`` (RK4 sub-step times the fastest rate of the linearisation at
#: rest).  At 0.05 the RK4 amplification factor of that mode is within 3e-9 of the exact
#: ``exp(h lambda)``, so the stiff armature pole is integrated essentially exactly.
RK4_STEP_RATE = 0.05

_NX_LEG = 6


def _check_lock(locked: str) -> LockMode:
    if locked == "none":
        return "none"
    if locked == "hip":
        return "hip"
    if locked == "knee":
        return "knee"
    raise PlantError(f"locked must be 'none', 'hip' or 'knee', got {locked!r}")


def _batch_array(value: ArrayLike, width: int, name: str, batch: int | None = None) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape (batch, {width}), got {arr.shape}")
    if batch is not None and arr.shape[0] != batch:
        raise ValueError(f"{name} has batch size {arr.shape[0]}, the state has {batch}")
    return arr


@dataclass(frozen=True)
class LegParams:
    """Physical parameters of one leg: two links, two motors, gravity, joint damping.

    Parameters
    ----------
    thigh, shank : LinkParams
        The links (see :class:`~imrac.plants._physical.LinkParams`).
    hip_motor, knee_motor : MotorParams
        Motors acting on ``q1`` (trunk-thigh) and ``q2`` (thigh-shank).
    g : float
        Gravitational acceleration, m/s^2.
    hip_damping_nms_per_rad, knee_damping_nms_per_rad : float
        Extra joint-side viscous damping (e.g. the wearer's passive joints), N m s/rad.

    Examples
    --------
    >>> from imrac.plants._joint import PRESETS
    >>> leg = virtual_leg(PRESETS["amiri2023:hip"], PRESETS["amiri2023:knee"])
    >>> round(leg.joint_model("hip", normalize_a1=0.001).a4, 4)
    4.6603
    """

    thigh: LinkParams
    shank: LinkParams
    hip_motor: MotorParams
    knee_motor: MotorParams
    g: float = STANDARD_GRAVITY
    hip_damping_nms_per_rad: float = 0.0
    knee_damping_nms_per_rad: float = 0.0

    def __post_init__(self) -> None:
        for name, kind in (
            ("thigh", LinkParams),
            ("shank", LinkParams),
            ("hip_motor", MotorParams),
            ("knee_motor", MotorParams),
        ):
            if not isinstance(getattr(self, name), kind):
                raise PlantError(f"LegParams.{name} must be a {kind.__name__}")
        for name in ("g", "hip_damping_nms_per_rad", "knee_damping_nms_per_rad"):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0 or (name == "g" and value == 0.0):
                what = "positive" if name == "g" else "non-negative"
                raise PlantError(f"LegParams.{name} must be finite and {what}, got {value!r}")
            object.__setattr__(self, name, value)

    def joint_model(self, joint: JointName, normalize_a1: float | None = None) -> JointModel:
        """RoM linearisation of one joint (other joint locked at 0), as a :class:`JointModel`.

        Parameters
        ----------
        joint : {"hip", "knee"}
            Moving joint.
        normalize_a1 : float, optional
            Scale the coefficients so that ``a1`` equals this value.

        Returns
        -------
        JointModel
            Voltage (V) to joint angle (rad).
        """
        if joint == "hip":
            motor, damping = self.hip_motor, self.hip_damping_nms_per_rad
        elif joint == "knee":
            motor, damping = self.knee_motor, self.knee_damping_nms_per_rad
        else:
            raise PlantError(f"joint must be 'hip' or 'knee', got {joint!r}")
        return joint_model_from_physical(
            motor,
            self.thigh,
            self.shank,
            joint,
            self.g,
            normalize_a1,
            joint_damping_nms_per_rad=damping,
            name=f"leg:{joint}",
        )


class LegModel:
    """Continuous-time nonlinear dynamics of one leg (2 DoF plus 2 armature currents).

    Parameters
    ----------
    params : LegParams
        Physical parameters.
    locked : {"none", "hip", "knee"}
        Joint held fixed at its initial angle (the papers' range-of-motion mode); its
        velocity is taken as zero and its angle never changes.  ``"none"``: both joints free.

    Examples
    --------
    >>> leg = LegModel(virtual_leg("amiri2023:hip", "amiri2023:knee"), locked="knee")
    >>> leg.rhs(np.zeros((1, 6)), np.array([[1.0, 0.0]])).shape
    (1, 6)
    """

    n_joints: int = 2
    nx: int = _NX_LEG

    def __init__(self, params: LegParams, locked: LockMode = "none") -> None:
        if not isinstance(params, LegParams):
            raise PlantError("LegModel needs a LegParams")
        self._params = params
        self._locked: LockMode = _check_lock(locked)
        th, sh = params.thigh, params.shank
        hm, km = params.hip_motor, params.knee_motor
        self._m11 = th.inertia_about_joint + sh.mass_kg * th.length_m**2
        self._h = sh.mass_kg * th.length_m * sh.com_m
        self._m22 = sh.inertia_about_joint
        self._g1 = params.g * (th.mass_kg * th.com_m + sh.mass_kg * th.length_m)
        self._g2 = params.g * sh.mass_kg * sh.com_m
        # M_q11 = m11 + 2 h cos q2 + m22 + N1^2 Jm1; M_q22 = m22 + N2^2 Jm2.
        self._m11_const = self._m11 + self._m22 + hm.reflected_inertia
        self._mq22 = self._m22 + km.reflected_inertia
        # Linear part in [dq1, dq2, i1, i2] -> [torque1, torque2, di1/dt - U1/L1, di2/dt - U2/L2].
        lin = np.zeros((4, 4))
        for k, (motor, damping) in enumerate(
            ((hm, params.hip_damping_nms_per_rad), (km, params.knee_damping_nms_per_rad))
        ):
            lin[k, k] = -(motor.reflected_friction + damping)
            lin[2 + k, k] = motor.joint_torque_constant
            lin[k, 2 + k] = -motor.joint_back_emf / motor.inductance_h
            lin[2 + k, 2 + k] = -motor.electrical_rate
        # A locked joint does not move: its velocity must not reach any torque or back-EMF.
        if self._locked == "hip":
            lin[0, :] = 0.0
        elif self._locked == "knee":
            lin[1, :] = 0.0
        self._lin = lin
        self._inv_ind = np.array([1.0 / hm.inductance_h, 1.0 / km.inductance_h])
        # Packed for the compiled kernel (layout documented in _leg_kernel).
        self._consts = np.concatenate(
            [
                [self._m11_const, self._mq22, self._m22, self._h, self._g1, self._g2],
                self._inv_ind,
                lin.reshape(-1),
            ]
        ).astype(np.float64)
        self._lock_code = {"none": 0, "hip": 1, "knee": 2}[self._locked]

    @property
    def params(self) -> LegParams:
        """The physical parameters."""
        return self._params

    @property
    def locked(self) -> LockMode:
        """Which joint is held fixed (``"none"``, ``"hip"`` or ``"knee"``)."""
        return self._locked

    def rhs(self, x: ArrayLike, u: ArrayLike, tau_ext: ArrayLike | None = None) -> FloatArray:
        """State derivative ``dx/dt`` for a batch of legs.

        Parameters
        ----------
        x : array_like, shape (batch, 6)
            ``[q1, q2, dq1, dq2, i1, i2]`` in rad, rad/s, A.
        u : array_like, shape (batch, 2)
            Hip and knee motor voltages, V.
        tau_ext : array_like, shape (batch, 2), optional
            External generalised torques on ``q1`` and ``q2`` (human-robot interaction),
            N m.  Default zero.

        Returns
        -------
        ndarray, shape (batch, 6)
            ``dx/dt``.
        """
        xa = _batch_array(x, _NX_LEG, "x")
        ua = _batch_array(u, 2, "u", xa.shape[0])
        ta = None if tau_ext is None else _batch_array(tau_ext, 2, "tau_ext", xa.shape[0])
        return self._rhs(xa, ua, ta)

    def _rhs(self, x: FloatArray, u: FloatArray, tau: FloatArray | None) -> FloatArray:
        t = np.zeros_like(u) if tau is None else np.ascontiguousarray(tau, dtype=np.float64)
        return np.asarray(
            leg_rhs(
                np.ascontiguousarray(x, dtype=np.float64),
                np.ascontiguousarray(u, dtype=np.float64),
                t,
                self._consts,
                self._lock_code,
            )
        )

    def fastest_rate(self) -> float:
        """Spectral radius (1/s) of the linearisation about the hanging rest state.

        This is the armature pole ``R/L`` (slightly moved by the back-EMF coupling) and sets
        the RK4 sub-step.  Computed by central differences of :meth:`rhs`.
        """
        eps = 1e-6
        eye = np.eye(_NX_LEG) * eps
        zeros_u = np.zeros((2 * _NX_LEG, 2))
        f = self._rhs(np.vstack([eye, -eye]), zeros_u, None)
        jac = (f[:_NX_LEG] - f[_NX_LEG:]).T / (2.0 * eps)
        return float(np.max(np.abs(np.linalg.eigvals(jac))))

    def default_substeps(self, dt: float) -> int:
        """Number of RK4 sub-steps per period ``dt`` so that ``h * rho <= RK4_STEP_RATE``."""
        dt = _check_dt(dt)
        return max(1, math.ceil(dt * self.fastest_rate() / RK4_STEP_RATE - 1e-9))

    def discretize(self, dt: float, substeps: int | None = None) -> LegStepper:
        """Fixed-step RK4 stepper with zero-order-hold inputs over each period ``dt``.

        Parameters
        ----------
        dt : float
            Control period in s (the voltage is held constant over it, as a PWM driver).
        substeps : int, optional
            RK4 steps per period.  Default: :meth:`default_substeps` (9 for the 2019
            presets and 5 for the 2023 presets at ``dt = 1 ms``).

        Returns
        -------
        LegStepper
        """
        n = self.default_substeps(dt) if substeps is None else substeps
        return LegStepper(self, dt, n)


def _check_dt(dt: float) -> float:
    value = check_period(dt, PlantError, "time step dt")
    return value


def _check_substeps(substeps: int) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    return int(substeps)


class LegStepper:
    """Discrete-time leg: classical RK4, ``substeps`` steps per period, inputs held (ZOH).

    Parameters
    ----------
    model : LegModel
        Continuous dynamics.
    dt : float
        Period in s.
    substeps : int
        RK4 steps per period.

    Examples
    --------
    >>> leg = LegModel(virtual_leg("amiri2023:hip", "amiri2023:knee"))
    >>> st = leg.discretize(1e-3)
    >>> x = st.initial_state(3)
    >>> st.output(st.step(x, np.full((3, 2), 0.01))).shape
    (3, 2)
    """

    n_joints: int = 2
    nx: int = _NX_LEG

    def __init__(self, model: LegModel, dt: float, substeps: int) -> None:
        self.model = model
        self.dt = _check_dt(dt)
        self.substeps = _check_substeps(substeps)

    def initial_state(self, batch: int, angles: ArrayLike | None = None) -> FloatArray:
        """Rest state: given joint angles (rad), zero velocities and currents.

        Parameters
        ----------
        batch : int
            Number of legs.
        angles : array_like, shape (batch, 2) or (2,), optional
            ``[q1, q2]`` in rad; default zero (hanging).

        Returns
        -------
        ndarray, shape (batch, 6)
        """
        return _initial_state(batch, angles, self.n_joints, self.nx, [0, 1])

    def step(self, x: ArrayLike, u: ArrayLike, torque: ArrayLike | None = None) -> FloatArray:
        """Advance by one period ``dt`` with voltage ``u`` and external torque held constant.

        Parameters
        ----------
        x : array_like, shape (batch, 6)
            State.
        u : array_like, shape (batch, 2)
            Hip and knee voltages, V.
        torque : array_like, shape (batch, 2), optional
            External generalised torques on ``q1``, ``q2``, N m.

        Returns
        -------
        ndarray, shape (batch, 6)
            New state (the input array is not modified).
        """
        xa = _batch_array(x, _NX_LEG, "x")
        ua = _batch_array(u, 2, "u", xa.shape[0])
        ta = None if torque is None else _batch_array(torque, 2, "torque", xa.shape[0])
        return self._advance(xa, ua, ta)

    def _advance(self, x: FloatArray, u: FloatArray, tau: FloatArray | None) -> FloatArray:
        m = self.model
        t = np.zeros_like(u) if tau is None else np.ascontiguousarray(tau, dtype=np.float64)
        return np.asarray(
            leg_rk4(
                np.ascontiguousarray(x, dtype=np.float64),
                np.ascontiguousarray(u, dtype=np.float64),
                t,
                m._consts,
                m._lock_code,
                self.dt / self.substeps,
                self.substeps,
            )
        )

    def output(self, x: ArrayLike) -> FloatArray:
        """Joint angles ``[q1, q2]`` (rad), shape (batch, 2)."""
        xa = _batch_array(x, _NX_LEG, "x")
        return xa[:, :2].copy()


def _initial_state(
    batch: int, angles: ArrayLike | None, n_joints: int, nx: int, angle_columns: list[int]
) -> FloatArray:
    if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    x = np.zeros((int(batch), nx))
    if angles is not None:
        a = np.asarray(angles, dtype=np.float64)
        if a.shape not in ((n_joints,), (batch, n_joints)):
            raise ValueError(
                f"angles must have shape ({n_joints},) or ({batch}, {n_joints}), got {a.shape}"
            )
        x[:, angle_columns] = a
    return x


class Exoskeleton:
    """Two legs on a fixed trunk: 4 DoF (left hip, left knee, right hip, right knee).

    The trunk (pelvis) is assumed fixed in space, as on a treadmill-suspended or
    test-stand exoskeleton, so the legs do not interact: each is a :class:`LegModel`.

    State layout: ``[left leg state (6), right leg state (6)]``, i.e.
    ``[qLH, qLK, dqLH, dqLK, iLH, iLK, qRH, qRK, dqRH, dqRK, iRH, iRK]``; inputs, torques
    and outputs are ordered ``[left hip, left knee, right hip, right knee]``.

    Parameters
    ----------
    left : LegParams
        Left leg.
    right : LegParams, optional
        Right leg; default the same as the left.
    locked : {"none", "hip", "knee"}
        Lock mode applied to both legs.

    Examples
    --------
    >>> exo = Exoskeleton(virtual_leg("amiri2023:hip", "amiri2023:knee"))
    >>> st = exo.discretize(1e-3)
    >>> st.output(st.initial_state(2)).shape
    (2, 4)
    """

    n_joints: int = 4
    nx: int = 2 * _NX_LEG

    def __init__(
        self, left: LegParams, right: LegParams | None = None, locked: LockMode = "none"
    ) -> None:
        right = left if right is None else right
        self.legs: tuple[LegModel, LegModel] = (
            LegModel(left, locked),
            LegModel(right, locked),
        )
        self.symmetric = left == right

    def rhs(self, x: ArrayLike, u: ArrayLike, tau_ext: ArrayLike | None = None) -> FloatArray:
        """State derivative for a batch, shapes (batch, 12), (batch, 4), (batch, 4).

        Parameters
        ----------
        x : array_like, shape (batch, 12)
            State (see the class docstring for the layout).
        u : array_like, shape (batch, 4)
            Voltages, V.
        tau_ext : array_like, shape (batch, 4), optional
            External generalised joint torques, N m.

        Returns
        -------
        ndarray, shape (batch, 12)
        """
        xa = _batch_array(x, self.nx, "x")
        ua = _batch_array(u, 4, "u", xa.shape[0])
        ta = None if tau_ext is None else _batch_array(tau_ext, 4, "tau_ext", xa.shape[0])
        left = self.legs[0]._rhs(xa[:, :6], ua[:, :2], None if ta is None else ta[:, :2])
        right = self.legs[1]._rhs(xa[:, 6:], ua[:, 2:], None if ta is None else ta[:, 2:])
        return np.concatenate([left, right], axis=1)

    def discretize(self, dt: float, substeps: int | None = None) -> ExoskeletonStepper:
        """RK4/ZOH stepper for both legs (same sub-step count for both).

        Parameters
        ----------
        dt : float
            Control period, s.
        substeps : int, optional
            RK4 steps per period; default the larger of the two legs' defaults.

        Returns
        -------
        ExoskeletonStepper
        """
        if substeps is None:
            substeps = max(leg.default_substeps(dt) for leg in self.legs)
        return ExoskeletonStepper(
            LegStepper(self.legs[0], dt, substeps),
            LegStepper(self.legs[1], dt, substeps),
            symmetric=self.symmetric,
        )


class ExoskeletonStepper:
    """Discrete-time 4-DoF exoskeleton built from two :class:`LegStepper`.

    Parameters
    ----------
    left, right : LegStepper
        Steppers of the two legs (same ``dt``).
    symmetric : bool
        If the two legs have identical parameters, both are integrated as one batch of
        ``2 * batch`` legs (one vectorised call instead of two).
    """

    n_joints: int = 4
    nx: int = 2 * _NX_LEG

    def __init__(self, left: LegStepper, right: LegStepper, *, symmetric: bool = False) -> None:
        if left.dt != right.dt or left.substeps != right.substeps:
            raise ValueError("both legs must use the same dt and substeps")
        self.left = left
        self.right = right
        self.dt = left.dt
        self.substeps = left.substeps
        self.symmetric = symmetric

    def initial_state(self, batch: int, angles: ArrayLike | None = None) -> FloatArray:
        """Rest state with angles ``[LH, LK, RH, RK]`` (rad), shape (batch, 12).

        Parameters
        ----------
        batch : int
            Number of exoskeletons.
        angles : array_like, shape (batch, 4) or (4,), optional
            Joint angles in rad; default zero.

        Returns
        -------
        ndarray, shape (batch, 12)
        """
        return _initial_state(batch, angles, self.n_joints, self.nx, [0, 1, 6, 7])

    def step(self, x: ArrayLike, u: ArrayLike, torque: ArrayLike | None = None) -> FloatArray:
        """Advance one period; ``u`` and ``torque`` are (batch, 4), ordered LH, LK, RH, RK.

        Parameters
        ----------
        x : array_like, shape (batch, 12)
            State.
        u : array_like, shape (batch, 4)
            Voltages, V.
        torque : array_like, shape (batch, 4), optional
            External generalised joint torques, N m.

        Returns
        -------
        ndarray, shape (batch, 12)
        """
        xa = _batch_array(x, self.nx, "x")
        ua = _batch_array(u, 4, "u", xa.shape[0])
        ta = None if torque is None else _batch_array(torque, 4, "torque", xa.shape[0])
        if self.symmetric:
            nb = xa.shape[0]
            xs = np.concatenate([xa[:, :6], xa[:, 6:]], axis=0)
            us = np.concatenate([ua[:, :2], ua[:, 2:]], axis=0)
            ts = None if ta is None else np.concatenate([ta[:, :2], ta[:, 2:]], axis=0)
            out = self.left._advance(xs, us, ts)
            return np.concatenate([out[:nb], out[nb:]], axis=1)
        left = self.left._advance(xa[:, :6], ua[:, :2], None if ta is None else ta[:, :2])
        right = self.right._advance(xa[:, 6:], ua[:, 2:], None if ta is None else ta[:, 2:])
        return np.concatenate([left, right], axis=1)

    def output(self, x: ArrayLike) -> FloatArray:
        """Joint angles ``[LH, LK, RH, RK]`` in rad, shape (batch, 4)."""
        xa = _batch_array(x, self.nx, "x")
        return xa[:, [0, 1, 6, 7]]


def virtual_leg(
    hip_model: JointModel | str,
    knee_model: JointModel | str,
    links: tuple[LinkParams, LinkParams] | None = None,
    *,
    gear_ratio: float = 100.0,
    resistance_ohm: float = 1.0,
    back_emf_v_s_per_rad: float = 0.0,
    g: float = STANDARD_GRAVITY,
) -> LegParams:
    """A leg whose RoM linearisations are exactly the given joint models.

    The motors come from :func:`~imrac.plants._physical.physical_from_joint_model`; the
    nonlinear :class:`LegModel` built from the result is a "virtual exoskeleton" that
    behaves like the identified models for small motions and adds gravity, inertial
    coupling and Coriolis effects for large ones.

    Parameters
    ----------
    hip_model, knee_model : JointModel or str
        Identified models (or preset names such as ``"amiri2023:hip"``).
    links : (LinkParams, LinkParams), optional
        (thigh, shank); default :func:`~imrac.plants._physical.default_links`.
    gear_ratio : float
        Gear ratio of both motors.
    resistance_ohm : float
        Armature resistance of both motors, ohm.
    back_emf_v_s_per_rad : float
        Motor-side back-EMF constant of both motors (default 0, the papers' form).
    g : float
        Gravitational acceleration, m/s^2.

    Returns
    -------
    LegParams

    Raises
    ------
    PlantError
        If a model cannot be reproduced with these links (see
        :func:`~imrac.plants._physical.physical_from_joint_model`).

    Examples
    --------
    >>> leg = virtual_leg("amiri2019:hip", "amiri2019:knee")
    >>> round(leg.hip_motor.electrical_rate, 2)
    432.34
    """
    thigh, shank = default_links() if links is None else links
    motors: list[MotorParams] = []
    for joint, model in (("hip", hip_model), ("knee", knee_model)):
        jm = as_joint_model(model)
        motors.append(
            physical_from_joint_model(
                jm,
                "hip" if joint == "hip" else "knee",
                thigh,
                shank,
                gear_ratio=gear_ratio,
                resistance_ohm=resistance_ohm,
                g=g,
                back_emf_v_s_per_rad=back_emf_v_s_per_rad,
            )
        )
    return LegParams(thigh=thigh, shank=shank, hip_motor=motors[0], knee_motor=motors[1], g=g)


def body_models(
    hip_model: JointModel | str, knee_model: JointModel | str, links: tuple[LinkParams, LinkParams]
) -> dict[str, JointModel]:
    """The joint models of the same exoskeleton on another body.

    The motors are those of :func:`virtual_leg` (the identified models on the default
    wearer's links); the links are ``links`` (e.g. :func:`~imrac.plants._physical.wearer_links`
    of a patient's record).  Each model is scaled to the identified model's ``a1``, so the
    default wearer gets the identified models back.

    Returns
    -------
    dict
        ``{"hip": JointModel, "knee": JointModel}`` (voltage in V to joint angle in rad).

    Examples
    --------
    >>> from imrac.plants._physical import wearer_links
    >>> heavy = body_models("amiri2023:hip", "amiri2023:knee", wearer_links(95, 0.46, 0.44))
    >>> light = body_models("amiri2023:hip", "amiri2023:knee", wearer_links(50, 0.40, 0.38))
    >>> heavy["hip"].b < light["hip"].b  # more inertia: less acceleration per volt
    True
    """
    hip, knee = as_joint_model(hip_model), as_joint_model(knee_model)
    leg = dataclasses.replace(virtual_leg(hip, knee), thigh=links[0], shank=links[1])
    return {
        "hip": dataclasses.replace(leg.joint_model("hip", normalize_a1=hip.a1), name="body:hip"),
        "knee": dataclasses.replace(leg.joint_model("knee", normalize_a1=knee.a1),
                                    name="body:knee"),
    }  # fmt: skip


_LINK_FIELDS: tuple[str, ...] = ("mass_kg", "length_m", "com_m", "inertia_kgm2")
_MOTOR_FIELDS: tuple[str, ...] = (
    "resistance_ohm", "inductance_h", "torque_constant_nm_per_a", "gear_ratio",
    "rotor_inertia_kgm2", "viscous_friction_nms_per_rad",
)  # fmt: skip
#: The physical parameters of a leg that enter its dynamics, as (part, field): every field of
#: the links and motors of :class:`LegParams` except the shank's length (only its centre of
#: mass and inertia enter), the back-EMF constants (0 in the virtual leg, the papers' form, so
#: a factor would change nothing) and gravity (not a plant property).
PHYSICAL_PARAMETERS: tuple[tuple[str, str], ...] = tuple(
    [("thigh", f) for f in _LINK_FIELDS]
    + [("shank", f) for f in _LINK_FIELDS if f != "length_m"]
    + [(part, f) for part in ("hip_motor", "knee_motor") for f in _MOTOR_FIELDS]
)


def scale_leg(nominal: LegParams, factors: ArrayLike) -> LegParams:
    """``nominal`` with each of :data:`PHYSICAL_PARAMETERS` multiplied by its factor.

    Parameters
    ----------
    nominal : LegParams
    factors : array_like (len(PHYSICAL_PARAMETERS),)

    Examples
    --------
    >>> leg = virtual_leg("amiri2023:hip", "amiri2023:knee")
    >>> f = np.ones(len(PHYSICAL_PARAMETERS)); f[0] = 1.1
    >>> round(scale_leg(leg, f).thigh.mass_kg / leg.thigh.mass_kg, 12)
    1.1
    """
    row = np.asarray(factors, dtype=float).reshape(-1)
    if row.size != len(PHYSICAL_PARAMETERS):
        raise PlantError(f"{len(PHYSICAL_PARAMETERS)} factors expected, got {row.size}")
    parts: dict[str, object] = {}
    for part in ("thigh", "shank", "hip_motor", "knee_motor"):
        obj = getattr(nominal, part)
        parts[part] = dataclasses.replace(obj, **{
            f: getattr(obj, f) * float(row[k])
            for k, (pt, f) in enumerate(PHYSICAL_PARAMETERS) if pt == part
        })  # fmt: skip
    return dataclasses.replace(nominal, **parts)  # type: ignore[arg-type]
