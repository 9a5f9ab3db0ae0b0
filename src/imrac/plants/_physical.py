"""Physical parameterisation of the joint models (Amiri et al. 2019, eqs 8-25, re-derived).

A joint of the exoskeleton is a DC motor (armature resistance ``R``, inductance ``L``,
torque constant ``Km``, back-EMF constant ``Kb``, rotor inertia ``Jm`` and viscous
friction ``Bm`` at the motor shaft) driving a link through a gearbox of ratio ``N``.
Under the papers' *range of motion* (RoM) condition one joint moves while the other is
held, and the linearisation about the hanging posture is

.. math::

    \\frac{\\theta(s)}{U(s)} = \\frac{N K_m}
        {(L s + R)(J s^2 + B s + K_g) + N^2 K_m K_b s}

with ``J = J_link + N^2 Jm``, ``B = N^2 Bm (+ joint damping)`` and the gravity
stiffness ``Kg``.  For the hip (knee locked straight) the whole leg is one rigid body,

    ``J_link = I1 + m1 d1^2 + I2 + m2 (l1 + d2)^2``,  ``Kg = g (m1 d1 + m2 (l1 + d2))``,

and for the knee (hip locked) only the shank swings,

    ``J_link = I2 + m2 d2^2``,  ``Kg = g m2 d2``.

Differences from the equations as printed in the 2019 paper (see ``docs/derivations.md``,
"Joint models from physics", for the derivation):

* eq 8 omits the back-EMF ``Kb N dtheta/dt``; its ``a13``/``a23`` therefore lack the
  ``N^2 Km Kb`` term.  ``Kb = 0`` recovers the printed form.
* eq 16 ``b = Km`` omits the gear ratio (joint torque is ``N Km i``); eq 12 adds the shaft
  inertia ``J`` without the ``N^2`` reflection (right only if ``J`` is already joint-side).
* eqs 17/18 contain ``L l1`` / ``R l1`` and eqs 22/23 ``L l2`` / ``R l2`` where the link
  inertias ``I1`` / ``I2`` belong (a length cannot be added to an inertia).
* eq 24 has ``d2 d2`` where ``d2`` belongs (compare eq 25: ``a24 = R Kg``, ``a23`` must hold
  ``L Kg``).
* eqs 17-20 use only the (1,1) entry of the absolute-angle mass matrix (eq 12) and the first
  gravity entry (eq 14), i.e. the shank is a point mass at the knee.  With the knee locked
  the shank is rigidly attached and contributes ``I2 + m2 d2^2 + 2 m2 l1 d2`` and
  ``g m2 d2``.
* eq 13's Coriolis/centrifugal terms: in absolute angles the correct vector is
  ``[m2 l1 d2 sin(phi1 - phi2) dphi2^2, -m2 l1 d2 sin(phi1 - phi2) dphi1^2]``; the paper
  prints ``sin(theta2 - theta1)`` (wrong sign) in the first and ``dtheta1 dtheta2`` in the
  second.  (This only matters for the nonlinear model in :mod:`imrac.plants._leg`.)

:func:`physical_from_joint_model` inverts the RoM linearisation: given an identified
third-order model and the links it returns a motor whose linearisation reproduces the
model exactly, which is what the "virtual exoskeleton" is built from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

import numpy as np

from ._joint import FloatArray, JointModel, PlantError, as_joint_model

__all__ = [
    "JointName",
    "LinkParams",
    "MotorParams",
    "default_links",
    "joint_model_from_physical",
    "physical_from_joint_model",
    "rom_link_terms",
    "torque_channel",
    "wearer_links",
]

JointName = Literal["hip", "knee"]

STANDARD_GRAVITY = 9.81


def _check_field(owner: str, name: str, value: object, *, positive: bool) -> float:
    try:
        fval = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PlantError(f"{owner}.{name} is not a number: {value!r}") from None
    if not math.isfinite(fval):
        raise PlantError(f"{owner}.{name} must be finite, got {value!r}")
    if positive and fval <= 0.0:
        raise PlantError(f"{owner}.{name} must be positive, got {fval:g}")
    if not positive and fval < 0.0:
        raise PlantError(f"{owner}.{name} must be non-negative, got {fval:g}")
    return fval


def _check_scalar(name: str, value: object, *, positive: bool = True) -> float:
    return _check_field("argument", name, value, positive=positive)


@dataclass(frozen=True)
class MotorParams:
    """Brushed DC motor with gearbox, as seen from the joint it drives.

    Armature: ``L di/dt = U - R i - Kb N dq/dt``; joint torque ``N Km i``; the rotor adds
    ``N^2 Jm`` to the joint inertia and ``N^2 Bm`` to its viscous friction.

    Parameters
    ----------
    resistance_ohm : float
        Armature resistance ``R`` in ohm (> 0).
    inductance_h : float
        Armature inductance ``L`` in H (> 0).
    torque_constant_nm_per_a : float
        Motor torque constant ``Km`` in N m/A at the motor shaft (> 0).
    back_emf_v_s_per_rad : float
        Back-EMF constant ``Kb`` in V s/rad at the motor shaft (>= 0).
    gear_ratio : float
        Gearbox reduction ``N`` (motor turns per joint turn, > 0).
    rotor_inertia_kgm2 : float
        Rotor (plus gearbox input) inertia ``Jm`` in kg m^2 at the motor shaft (>= 0).
    viscous_friction_nms_per_rad : float
        Viscous friction ``Bm`` in N m s/rad at the motor shaft (>= 0).

    Examples
    --------
    >>> m = MotorParams(1.0, 2e-3, 0.5, 0.0, 100.0, 1e-5, 1e-3)
    >>> round(m.electrical_rate, 1), round(m.reflected_inertia, 3)
    (500.0, 0.1)
    """

    resistance_ohm: float
    inductance_h: float
    torque_constant_nm_per_a: float
    back_emf_v_s_per_rad: float
    gear_ratio: float
    rotor_inertia_kgm2: float
    viscous_friction_nms_per_rad: float

    def __post_init__(self) -> None:
        strictly_positive = {
            "resistance_ohm",
            "inductance_h",
            "torque_constant_nm_per_a",
            "gear_ratio",
        }
        for f in fields(self):
            value = _check_field(
                "MotorParams", f.name, getattr(self, f.name), positive=f.name in strictly_positive
            )
            object.__setattr__(self, f.name, value)

    @property
    def electrical_rate(self) -> float:
        """``R / L`` in 1/s: minus the armature pole with the rotor held."""
        return self.resistance_ohm / self.inductance_h

    @property
    def joint_torque_constant(self) -> float:
        """``N Km``: joint torque per ampere, N m/A."""
        return self.gear_ratio * self.torque_constant_nm_per_a

    @property
    def joint_back_emf(self) -> float:
        """``N Kb``: armature voltage per joint speed, V s/rad."""
        return self.gear_ratio * self.back_emf_v_s_per_rad

    @property
    def reflected_inertia(self) -> float:
        """``N^2 Jm``: rotor inertia seen at the joint, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia_kgm2

    @property
    def reflected_friction(self) -> float:
        """``N^2 Bm``: motor viscous friction seen at the joint, N m s/rad."""
        return self.gear_ratio**2 * self.viscous_friction_nms_per_rad


@dataclass(frozen=True)
class LinkParams:
    """Rigid link of the leg (exoskeleton link plus the strapped human segment).

    Parameters
    ----------
    mass_kg : float
        Link mass in kg (> 0).
    length_m : float
        Joint-to-joint length in m (> 0); only the thigh's length enters the dynamics.
    com_m : float
        Distance from the proximal joint to the centre of mass along the link, m (>= 0).
    inertia_kgm2 : float
        Moment of inertia about the link's own centre of mass (sagittal axis), kg m^2 (>= 0).

    Examples
    --------
    >>> rod = LinkParams(2.0, 0.4, 0.2, 2.0 * 0.4**2 / 12)
    >>> round(rod.inertia_about_joint, 4)  # m l^2 / 3
    0.1067
    """

    mass_kg: float
    length_m: float
    com_m: float
    inertia_kgm2: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = _check_field(
                "LinkParams",
                f.name,
                getattr(self, f.name),
                positive=f.name in {"mass_kg", "length_m"},
            )
            object.__setattr__(self, f.name, value)

    @property
    def inertia_about_joint(self) -> float:
        """``I + m d^2``: inertia about the proximal joint, kg m^2 (parallel-axis theorem)."""
        return self.inertia_kgm2 + self.mass_kg * self.com_m**2


def default_links() -> tuple[LinkParams, LinkParams]:
    """Plausible (thigh, shank) links for the papers' exoskeleton with a wearer.

    Thigh 0.42 m and shank 0.40 m as in the 2023 paper (Section 2.1).  Each link is the
    wearer's segment (de Leva 1996 male segment parameters for a 60 kg subject: thigh
    14.16 % of body mass, centre of mass at 40.95 % of the length, radius of gyration
    32.9 %; shank 4.33 %, 44.59 %, 25.5 %) plus an aluminium exoskeleton link (1.2 kg
    thigh, 0.5 kg shank, uniform) and, on the thigh, a 1.5 kg knee actuator at the knee.
    The foot is not included: the identified knee models need an equivalent pendulum
    length below 0.31 m, which a hanging foot makes impossible (see the docs).

    Returns
    -------
    thigh, shank : LinkParams
        Rounded composite parameters: thigh 11.2 kg, CoM 0.209 m, I = 0.26 kg m^2;
        shank 3.1 kg, CoM 0.182 m, I = 0.034 kg m^2.

    Examples
    --------
    >>> thigh, shank = default_links()
    >>> thigh.length_m, shank.length_m
    (0.42, 0.4)
    """
    thigh = LinkParams(mass_kg=11.2, length_m=0.42, com_m=0.209, inertia_kgm2=0.26)
    shank = LinkParams(mass_kg=3.1, length_m=0.40, com_m=0.182, inertia_kgm2=0.034)
    return thigh, shank


# de Leva (1996), male: (share of body mass, centre of mass from the proximal joint and
# radius of gyration about it in the sagittal plane, both as shares of the segment length).
_DE_LEVA_THIGH = (0.1416, 0.4095, 0.329)
_DE_LEVA_SHANK = (0.0433, 0.4459, 0.255)
# The papers' exoskeleton: uniform aluminium links and the knee actuator on the thigh.
_EXO_THIGH_KG, _EXO_SHANK_KG, _KNEE_ACTUATOR_KG = 1.2, 0.5, 1.5


def wearer_links(
    body_mass_kg: float, thigh_length_m: float, shank_length_m: float
) -> tuple[LinkParams, LinkParams]:
    """(thigh, shank) links of the exoskeleton strapped to a wearer of this body.

    The composition of :func:`default_links` (de Leva 1996 segments plus the exoskeleton's
    links and knee actuator) for any body mass and segment lengths, unrounded: the links a
    patient's record gives.

    Parameters
    ----------
    body_mass_kg : float
        The wearer's body mass, kg (> 0).
    thigh_length_m, shank_length_m : float
        Hip-to-knee and knee-to-ankle lengths, m (> 0); the exoskeleton's links are taken
        to be as long.

    Returns
    -------
    thigh, shank : LinkParams

    Examples
    --------
    >>> thigh, shank = wearer_links(60.0, 0.42, 0.40)
    >>> round(thigh.mass_kg, 1), round(shank.com_m, 3)  # default_links(), rounded
    (11.2, 0.182)
    """
    m = _check_scalar("body_mass_kg", body_mass_kg)
    lt = _check_scalar("thigh_length_m", thigh_length_m)
    ls = _check_scalar("shank_length_m", shank_length_m)

    def composite(parts: list[tuple[float, float, float]], length: float) -> LinkParams:
        # parts: (mass, centre of mass, inertia about its own centre of mass)
        mass = sum(p[0] for p in parts)
        com = sum(p[0] * p[1] for p in parts) / mass
        inertia = sum(p[2] + p[0] * (p[1] - com) ** 2 for p in parts)
        return LinkParams(mass, length, com, inertia)

    def segment(shares: tuple[float, float, float], length: float) -> tuple[float, float, float]:
        mass_share, com_share, gyration_share = shares
        mass = mass_share * m
        return mass, com_share * length, mass * (gyration_share * length) ** 2

    def rod(mass: float, length: float) -> tuple[float, float, float]:
        return mass, length / 2, mass * length**2 / 12

    thigh = composite([segment(_DE_LEVA_THIGH, lt), rod(_EXO_THIGH_KG, lt),
                       (_KNEE_ACTUATOR_KG, lt, 0.0)], lt)  # fmt: skip
    shank = composite([segment(_DE_LEVA_SHANK, ls), rod(_EXO_SHANK_KG, ls)], ls)
    return thigh, shank


def _check_joint(joint: str) -> JointName:
    if joint == "hip":
        return "hip"
    if joint == "knee":
        return "knee"
    raise PlantError(f"joint must be 'hip' or 'knee', got {joint!r}")


def rom_link_terms(
    thigh: LinkParams, shank: LinkParams, joint: str, g: float = STANDARD_GRAVITY
) -> tuple[float, float]:
    """Link inertia and gravity stiffness of one joint under the RoM condition.

    Linearisation about the hanging posture ``q = 0`` with the other joint locked at 0.

    Parameters
    ----------
    thigh, shank : LinkParams
        The two links.
    joint : {"hip", "knee"}
        Moving joint.  Hip: the knee is locked, the whole leg swings as one rigid body.
        Knee: the hip is locked, only the shank swings.
    g : float
        Gravitational acceleration in m/s^2.

    Returns
    -------
    j_link : float
        Inertia of the moving links about the joint axis, kg m^2 (no rotor).
    k_gravity : float
        Gravity stiffness ``d(torque)/d(angle)`` at ``q = 0``, N m/rad.

    Examples
    --------
    >>> th, sh = default_links()
    >>> j, k = rom_link_terms(th, sh, "knee")
    >>> round(k / j, 2)  # squared pendulum frequency, rad^2/s^2
    40.49
    """
    which = _check_joint(joint)
    g = _check_scalar("g", g)
    if which == "hip":
        far = thigh.length_m + shank.com_m
        j_link = thigh.inertia_about_joint + shank.inertia_kgm2 + shank.mass_kg * far**2
        k_gravity = g * (thigh.mass_kg * thigh.com_m + shank.mass_kg * far)
    else:
        j_link = shank.inertia_about_joint
        k_gravity = g * shank.mass_kg * shank.com_m
    return j_link, k_gravity


def joint_model_from_physical(
    motor: MotorParams,
    thigh: LinkParams,
    shank: LinkParams,
    joint: JointName,
    g: float = STANDARD_GRAVITY,
    normalize_a1: float | None = None,
    *,
    joint_damping_nms_per_rad: float = 0.0,
    name: str = "",
) -> JointModel:
    """RoM transfer function ``theta/U`` of one joint from its physical parameters.

    ``b = N Km``, ``a1 = L J``, ``a2 = R J + L B``, ``a3 = R B + L Kg + N^2 Km Kb``,
    ``a4 = R Kg`` with ``J = J_link + N^2 Jm`` and ``B = N^2 Bm + joint damping``
    (the corrected 2019 eqs 15-25; see the module docstring).

    Parameters
    ----------
    motor : MotorParams
        Motor driving the moving joint.
    thigh, shank : LinkParams
        Leg links.
    joint : {"hip", "knee"}
        Moving joint; the other one is locked at 0 (hanging posture).
    g : float
        Gravitational acceleration, m/s^2.
    normalize_a1 : float, optional
        If given, all five coefficients are scaled so that ``a1`` equals this value
        (the papers print ``a1 = 0.001``).  The transfer function is unchanged.
    joint_damping_nms_per_rad : float
        Extra joint-side viscous damping (e.g. the wearer's passive joint), N m s/rad.
    name : str
        Label of the returned model.

    Returns
    -------
    JointModel
        Voltage (V) to joint angle (rad).

    Examples
    --------
    >>> th, sh = default_links()
    >>> m = MotorParams(1.0, 2.3e-3, 2.7, 0.0, 100.0, 1e-5, 1.6e-3)
    >>> jm = joint_model_from_physical(m, th, sh, "hip", normalize_a1=0.001)
    >>> jm.a1
    0.001
    """
    j_link, k_gravity = rom_link_terms(thigh, shank, joint, g)
    damping = _check_scalar("joint_damping_nms_per_rad", joint_damping_nms_per_rad, positive=False)
    r, ind = motor.resistance_ohm, motor.inductance_h
    j = j_link + motor.reflected_inertia
    b_visc = motor.reflected_friction + damping
    coeffs = np.array(
        [
            motor.joint_torque_constant,
            ind * j,
            r * j + ind * b_visc,
            r * b_visc + ind * k_gravity + motor.joint_torque_constant * motor.joint_back_emf,
            r * k_gravity,
        ]
    )
    if normalize_a1 is not None:
        coeffs = coeffs * (_check_scalar("normalize_a1", normalize_a1) / coeffs[1])
    b, a1, a2, a3, a4 = (float(c) for c in coeffs)
    return JointModel(b, a1, a2, a3, a4, name=name)


def _admissible_electrical_rate(alpha: FloatArray, extra: float) -> float:
    """Largest real root ``x`` in ``(0, alpha2]`` of ``x^3 - a2 x^2 + (a3 - E) x - a4``."""
    a2, a3, a4 = (float(v) for v in alpha)
    poly = np.array([1.0, -a2, a3 - extra, -a4])
    roots = np.roots(poly)
    scale = max(1.0, float(np.max(np.abs(roots))))
    real = roots[np.abs(roots.imag) <= 1e-9 * scale].real
    # Newton polish: np.roots goes through an eigenvalue solver, a couple of Newton steps
    # bring the root to full precision so the round trip is exact to ~1e-15.
    dpoly = np.polyder(poly)
    polished = []
    for x0 in real:
        x = float(x0)
        for _ in range(3):
            d = float(np.polyval(dpoly, x))
            if d == 0.0:
                break
            x -= float(np.polyval(poly, x)) / d
        polished.append(x)
    # A root a hair above alpha2 is B = 0 up to rounding; accept it and clip later.
    ok = [x for x in polished if x > 0.0 and x <= a2 * (1.0 + 1e-12)]
    if not ok:
        raise PlantError(
            "no admissible electrical pole: x^3 - a2 x^2 + (a3 - E) x - a4 has no real root in "
            f"(0, a2] (a2={a2:g}, a3={a3:g}, a4={a4:g}, back-EMF share E={extra:g}); "
            "the back-EMF constant is too large for this model"
        )
    # The largest root gives the largest total inertia J = x Kg / alpha4, the most room
    # for the links; it is also the usual physical case (armature much faster than links).
    return max(ok)


def physical_from_joint_model(
    model: JointModel | object,
    joint: JointName,
    thigh: LinkParams,
    shank: LinkParams,
    *,
    gear_ratio: float,
    resistance_ohm: float,
    g: float = STANDARD_GRAVITY,
    back_emf_v_s_per_rad: float = 0.0,
    joint_damping_nms_per_rad: float = 0.0,
) -> MotorParams:
    """Motor parameters whose RoM linearisation with the given links equals ``model``.

    Inverse of :func:`joint_model_from_physical`.  With ``alpha_k = a_k / a1`` and
    ``beta = b / a1`` the monic RoM denominator gives, for ``x = R / L``::

        alpha4 = x Kg / J,  alpha2 = x + B / J,  beta = N Km / (L J),
        alpha3 = x B / J + Kg / J + beta N Kb,

    so ``x`` is a real root of ``x^3 - alpha2 x^2 + (alpha3 - beta N Kb) x - alpha4`` (with
    ``Kb = 0``, minus a real pole of the model).  The largest root in ``(0, alpha2]`` is
    used; then ``J = x Kg / alpha4``, ``B = J (alpha2 - x)``, ``L = R / x``,
    ``Km = beta L J / N``, ``Jm = (J - J_link) / N^2``, ``Bm = (B - joint damping) / N^2``.

    Parameters
    ----------
    model : JointModel
        Identified model (voltage in V to joint angle in rad).
    joint : {"hip", "knee"}
        Which joint the model describes (decides ``J_link`` and ``Kg``).
    thigh, shank : LinkParams
        Links of the leg.
    gear_ratio : float
        Gear ratio ``N`` (> 0); free, it only scales ``Km``, ``Jm`` and ``Bm``.
    resistance_ohm : float
        Armature resistance ``R`` in ohm (> 0); free, it scales ``L`` and ``Km``.
    g : float
        Gravitational acceleration, m/s^2.
    back_emf_v_s_per_rad : float
        Motor-side back-EMF constant ``Kb`` (>= 0).  Every identified model leaves room only
        for a very small ``Kb``; 0 reproduces the papers' printed (back-EMF-free) form.
    joint_damping_nms_per_rad : float
        Joint-side damping that is *not* the motor's (it is subtracted from ``B``).

    Returns
    -------
    MotorParams
        Motor such that ``joint_model_from_physical(result, thigh, shank, joint, g,
        joint_damping_nms_per_rad=...)`` equals ``model`` up to a common scale.

    Raises
    ------
    PlantError
        If no admissible electrical pole exists (``Kb`` too large) or the links are too
        inertial / too weakly restored by gravity for the model (negative rotor inertia),
        or the extra joint damping exceeds the model's total damping.

    Examples
    --------
    >>> from imrac.plants._joint import PRESETS
    >>> th, sh = default_links()
    >>> m = physical_from_joint_model(
    ...     PRESETS["amiri2023:knee"], "knee", th, sh, gear_ratio=100.0, resistance_ohm=1.0
    ... )
    >>> round(m.electrical_rate, 2)  # minus the model's real pole
    54.26
    """
    which = _check_joint(joint)
    n = _check_scalar("gear_ratio", gear_ratio)
    r = _check_scalar("resistance_ohm", resistance_ohm)
    kb = _check_scalar("back_emf_v_s_per_rad", back_emf_v_s_per_rad, positive=False)
    damping = _check_scalar("joint_damping_nms_per_rad", joint_damping_nms_per_rad, positive=False)
    j_link, k_gravity = rom_link_terms(thigh, shank, which, g)

    model = as_joint_model(model)
    alpha = model.den[1:] / model.a1
    beta = model.b / model.a1
    x = _admissible_electrical_rate(alpha, beta * n * kb)
    a2, _, a4 = (float(v) for v in alpha)
    j_total = x * k_gravity / a4
    b_total = max(j_total * (a2 - x), 0.0)
    inductance = r / x
    km = beta * inductance * j_total / n

    rotor = j_total - j_link
    if rotor < -1e-12 * j_total:
        raise PlantError(
            f"links too inertial for the {which} model: it needs a total joint inertia "
            f"J = {j_total:.6g} kg m^2 for the gravity stiffness Kg = {k_gravity:.6g} N m/rad "
            f"(Kg/J = {k_gravity / j_total:.4g} s^-2), but the links alone have "
            f"{j_link:.6g} kg m^2 (Kg/J_link = {k_gravity / j_link:.4g} s^-2); use lighter "
            "links or move their centres of mass towards the joint"
        )
    motor_damping = b_total - damping
    if motor_damping < -1e-12 * max(b_total, 1.0):
        raise PlantError(
            f"joint_damping_nms_per_rad = {damping:g} exceeds the {which} model's total "
            f"viscous damping B = {b_total:.6g} N m s/rad"
        )
    return MotorParams(
        resistance_ohm=r,
        inductance_h=inductance,
        torque_constant_nm_per_a=km,
        back_emf_v_s_per_rad=kb,
        gear_ratio=n,
        rotor_inertia_kgm2=max(rotor, 0.0) / n**2,
        viscous_friction_nms_per_rad=max(motor_damping, 0.0) / n**2,
    )


def torque_channel(motor: MotorParams, model: JointModel | object) -> FloatArray:
    """Numerator ``[c1, c0]`` of the torque-to-angle channel in ``model``'s scaling.

    With an external joint torque ``tau`` the RoM linearisation reads
    ``theta = (N Km U + (L s + R) tau) / den``; ``model`` carries the same denominator
    scaled so that its numerator is ``b``, hence ``[c1, c0] = [L, R] * b / (N Km)``.
    Pass the result as ``torque_num`` to :class:`imrac.sim.ZOHPlant`.

    Parameters
    ----------
    motor : MotorParams
        The joint's motor (as returned by :func:`physical_from_joint_model`).
    model : JointModel or anything :func:`imrac.plants.as_joint_model` takes
        The joint model (any normalisation).

    Returns
    -------
    ndarray (2,)
        ``[c1, c0]`` in rad s / (N m) and rad / (N m) times the denominator's scale.

    Examples
    --------
    >>> th, sh = default_links()
    >>> m = MotorParams(1.0, 2.3e-3, 2.7, 0.0, 100.0, 1e-5, 1.6e-3)
    >>> jm = joint_model_from_physical(m, th, sh, "hip")
    >>> torque_channel(m, jm).tolist()
    [0.0023, 1.0]
    """
    scale = as_joint_model(model).b / motor.joint_torque_constant
    return np.array([motor.inductance_h * scale, motor.resistance_ohm * scale])
