"""Physical parameterisation of the joint models: forward map, inverse, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imrac.plants._joint import PRESETS, JointModel, PlantError
from imrac.plants._physical import (
    LinkParams,
    MotorParams,
    default_links,
    joint_model_from_physical,
    physical_from_joint_model,
    rom_link_terms,
)

G = 9.81

# Deliberately "generic" numbers (every term non-zero, back-EMF included) so that a
# coefficient landing in the wrong place cannot cancel out.
MOTOR = MotorParams(
    resistance_ohm=1.7,
    inductance_h=3.1e-3,
    torque_constant_nm_per_a=0.21,
    back_emf_v_s_per_rad=0.19,
    gear_ratio=64.0,
    rotor_inertia_kgm2=2.3e-5,
    viscous_friction_nms_per_rad=4.0e-4,
)
THIGH = LinkParams(mass_kg=7.3, length_m=0.42, com_m=0.19, inertia_kgm2=0.11)
SHANK = LinkParams(mass_kg=3.4, length_m=0.40, com_m=0.17, inertia_kgm2=0.045)


def monic(model: JointModel) -> np.ndarray:
    """``[b, a1, a2, a3, a4] / a1``: the scale-free form of a transfer function."""
    return model.coefficients / model.a1


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / np.abs(b)))


# -- validation ---------------------------------------------------------------------------


MOTOR_FIELDS = dict(
    resistance_ohm=1.0,
    inductance_h=1e-3,
    torque_constant_nm_per_a=0.1,
    back_emf_v_s_per_rad=0.1,
    gear_ratio=50.0,
    rotor_inertia_kgm2=1e-5,
    viscous_friction_nms_per_rad=1e-4,
)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("resistance_ohm", 0.0),
        ("inductance_h", -1e-3),
        ("torque_constant_nm_per_a", math.nan),
        ("back_emf_v_s_per_rad", -0.1),
        ("gear_ratio", math.inf),
        ("rotor_inertia_kgm2", -1e-9),
        ("viscous_friction_nms_per_rad", "abc"),
    ],
)
def test_motor_params_reject_bad_field(field: str, value: object) -> None:
    kwargs: dict[str, object] = {**MOTOR_FIELDS, field: value}
    with pytest.raises(PlantError, match=field):
        MotorParams(**kwargs)  # type: ignore[arg-type]


def test_motor_params_accept_zero_where_physical() -> None:
    m = MotorParams(**{**MOTOR_FIELDS, "back_emf_v_s_per_rad": 0, "rotor_inertia_kgm2": 0})
    assert m.back_emf_v_s_per_rad == 0.0
    assert isinstance(m.rotor_inertia_kgm2, float)


@pytest.mark.parametrize(
    ("field", "value"),
    [("mass_kg", 0.0), ("length_m", -0.4), ("com_m", -0.01), ("inertia_kgm2", math.nan)],
)
def test_link_params_reject_bad_field(field: str, value: float) -> None:
    kwargs = {"mass_kg": 3.0, "length_m": 0.4, "com_m": 0.2, "inertia_kgm2": 0.04, field: value}
    with pytest.raises(PlantError, match=field):
        LinkParams(**kwargs)


def test_unknown_joint_is_rejected() -> None:
    with pytest.raises(PlantError, match="hip"):
        joint_model_from_physical(MOTOR, THIGH, SHANK, "ankle")  # type: ignore[arg-type]


def test_motor_derived_quantities() -> None:
    assert MOTOR.electrical_rate == pytest.approx(1.7 / 3.1e-3, rel=1e-15)
    assert MOTOR.reflected_inertia == pytest.approx(64.0**2 * 2.3e-5, rel=1e-15)
    assert MOTOR.joint_torque_constant == pytest.approx(64.0 * 0.21, rel=1e-15)


# -- forward map ---------------------------------------------------------------------------


def link_terms_by_hand(joint: str) -> tuple[float, float]:
    """Rigid-body inertia and gravity stiffness at q = 0 by the parallel-axis theorem."""
    m1, l1, d1, i1 = THIGH.mass_kg, THIGH.length_m, THIGH.com_m, THIGH.inertia_kgm2
    m2, d2, i2 = SHANK.mass_kg, SHANK.com_m, SHANK.inertia_kgm2
    if joint == "hip":
        # potential energy -g (m1 d1 + m2 (l1 + d2)) cos q  ->  stiffness at q = 0
        return i1 + m1 * d1**2 + i2 + m2 * (l1 + d2) ** 2, G * (m1 * d1 + m2 * (l1 + d2))
    return i2 + m2 * d2**2, G * m2 * d2


@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_forward_matches_block_diagram_algebra(joint: str) -> None:
    j_link, kg = link_terms_by_hand(joint)
    n = MOTOR.gear_ratio
    j = j_link + n**2 * MOTOR.rotor_inertia_kgm2
    b = n**2 * MOTOR.viscous_friction_nms_per_rad
    # Forward path: armature 1/(Ls+R) -> torque N Km -> mechanics 1/(J s^2 + B s + Kg);
    # feedback: back-EMF N Kb s.  theta/U = P / (1 + P N Kb s), P = N Km / (arm * mech).
    arm = np.array([MOTOR.inductance_h, MOTOR.resistance_ohm])
    mech = np.array([j, b, kg])
    fwd_den = np.polymul(arm, mech)
    gain = n * MOTOR.torque_constant_nm_per_a
    closed_den = np.polyadd(fwd_den, gain * np.array([n * MOTOR.back_emf_v_s_per_rad, 0.0]))

    model = joint_model_from_physical(MOTOR, THIGH, SHANK, joint)  # type: ignore[arg-type]
    np.testing.assert_allclose(model.den, closed_den, rtol=1e-13)
    assert model.b == pytest.approx(gain, rel=1e-15)


@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_rom_link_terms_by_hand(joint: str) -> None:
    j_ref, k_ref = link_terms_by_hand(joint)
    j, k = rom_link_terms(THIGH, SHANK, joint, G)
    assert j == pytest.approx(j_ref, rel=1e-14)
    assert k == pytest.approx(k_ref, rel=1e-14)


def test_without_back_emf_the_electrical_pole_separates() -> None:
    motor = MotorParams(**{**MOTOR_FIELDS, "back_emf_v_s_per_rad": 0.0})
    model = joint_model_from_physical(motor, THIGH, SHANK, "knee")
    poles = np.roots(model.den)
    assert np.min(np.abs(poles + motor.electrical_rate)) < 1e-9 * motor.electrical_rate
    # ... and with back-EMF it does not.
    coupled = np.roots(joint_model_from_physical(MOTOR, THIGH, SHANK, "knee").den)
    assert np.min(np.abs(coupled + MOTOR.electrical_rate)) > 1e-3 * MOTOR.electrical_rate


def test_normalize_a1_rescales_without_changing_the_transfer_function() -> None:
    raw = joint_model_from_physical(MOTOR, THIGH, SHANK, "hip")
    norm = joint_model_from_physical(MOTOR, THIGH, SHANK, "hip", normalize_a1=0.001)
    assert norm.a1 == pytest.approx(0.001, rel=1e-15)
    np.testing.assert_allclose(monic(norm), monic(raw), rtol=1e-14)
    with pytest.raises(PlantError, match="normalize_a1"):
        joint_model_from_physical(MOTOR, THIGH, SHANK, "hip", normalize_a1=-1.0)


def test_joint_damping_adds_to_motor_friction() -> None:
    extra = 0.7
    with_damping = joint_model_from_physical(
        MOTOR, THIGH, SHANK, "hip", joint_damping_nms_per_rad=extra
    )
    bm = MOTOR.viscous_friction_nms_per_rad + extra / MOTOR.gear_ratio**2
    shifted = MotorParams(**{**MOTOR.__dict__, "viscous_friction_nms_per_rad": bm})
    np.testing.assert_allclose(
        with_damping.coefficients,
        joint_model_from_physical(shifted, THIGH, SHANK, "hip").coefficients,
        rtol=1e-13,
    )


# -- inverse -----------------------------------------------------------------------------


def real_pole(model: JointModel) -> float:
    p = np.roots(model.den)
    return float(p[np.argmin(np.abs(p.imag))].real)


@pytest.mark.parametrize("key", sorted(PRESETS))
def test_inverse_round_trip_on_presets(key: str) -> None:
    preset = PRESETS[key]
    joint = key.split(":")[1]
    thigh, shank = default_links()
    motor = physical_from_joint_model(
        preset,
        joint,  # type: ignore[arg-type]
        thigh,
        shank,
        gear_ratio=100.0,
        resistance_ohm=1.0,
    )
    back = joint_model_from_physical(motor, thigh, shank, joint)  # type: ignore[arg-type]
    assert rel_err(monic(back), monic(preset)) < 1e-9
    # With Kb = 0 the armature pole -R/L is the preset's own real pole.
    assert motor.electrical_rate == pytest.approx(-real_pole(preset), rel=1e-9)
    # The default links leave a strictly positive rotor inertia and friction.
    assert motor.rotor_inertia_kgm2 > 0.0
    assert motor.viscous_friction_nms_per_rad > 0.0
    assert motor.resistance_ohm == 1.0
    assert motor.gear_ratio == 100.0


@pytest.mark.parametrize("key", ["amiri2019:hip", "amiri2023:knee"])
def test_inverse_round_trip_with_back_emf(key: str) -> None:
    preset = PRESETS[key]
    joint = key.split(":")[1]
    thigh, shank = default_links()
    alpha = preset.den / preset.a1
    beta = preset.b / preset.a1
    n = 80.0
    # Largest back-EMF share with a root in (0, alpha2]: E_max = alpha3 - alpha4 / alpha2.
    kb = 0.5 * (alpha[2] - alpha[3] / alpha[1]) / (beta * n)
    motor = physical_from_joint_model(
        preset,
        joint,  # type: ignore[arg-type]
        thigh,
        shank,
        gear_ratio=n,
        resistance_ohm=2.5,
        back_emf_v_s_per_rad=kb,
    )
    back = joint_model_from_physical(motor, thigh, shank, joint)  # type: ignore[arg-type]
    assert rel_err(monic(back), monic(preset)) < 1e-9
    assert motor.back_emf_v_s_per_rad == kb
    # The back-EMF takes over part of the damping: armature faster than the real pole.
    assert motor.electrical_rate > -real_pole(preset) * (1.0 + 1e-6)


def test_inverse_with_external_joint_damping() -> None:
    preset = PRESETS["amiri2023:hip"]
    thigh, shank = default_links()
    motor = physical_from_joint_model(
        preset,
        "hip",
        thigh,
        shank,
        gear_ratio=100.0,
        resistance_ohm=1.0,
        joint_damping_nms_per_rad=2.0,
    )
    back = joint_model_from_physical(motor, thigh, shank, "hip", joint_damping_nms_per_rad=2.0)
    assert rel_err(monic(back), monic(preset)) < 1e-9
    with pytest.raises(PlantError, match="exceeds"):
        physical_from_joint_model(
            preset,
            "hip",
            thigh,
            shank,
            gear_ratio=100.0,
            resistance_ohm=1.0,
            joint_damping_nms_per_rad=1e3,
        )


def test_inverse_rejects_too_inertial_links() -> None:
    thigh, shank = default_links()
    # A hanging foot (0.9 kg, 0.44 m below the knee) lengthens the shank pendulum beyond
    # what the 2023 knee model allows (Kg/J >= alpha4/x = 31.9 s^-2).
    m = shank.mass_kg + 0.9
    d = (shank.mass_kg * shank.com_m + 0.9 * 0.44) / m
    inertia = shank.inertia_kgm2 + shank.mass_kg * (shank.com_m - d) ** 2 + 0.9 * (0.44 - d) ** 2
    with_foot = LinkParams(m, shank.length_m, d, inertia)
    with pytest.raises(PlantError, match="too inertial"):
        physical_from_joint_model(
            PRESETS["amiri2023:knee"],
            "knee",
            thigh,
            with_foot,
            gear_ratio=100.0,
            resistance_ohm=1.0,
        )
    # A uniform 0.82 m leg has Kg/J = 1.5 g / 0.82 = 17.9 s^-2 < 20.7: hip infeasible.
    rod1 = LinkParams(5.0, 0.42, 0.21, 5.0 * 0.42**2 / 12)
    rod2 = LinkParams(5.0 * 0.40 / 0.42, 0.40, 0.20, 5.0 * 0.40 / 0.42 * 0.40**2 / 12)
    with pytest.raises(PlantError, match="too inertial"):
        physical_from_joint_model(
            PRESETS["amiri2019:hip"], "hip", rod1, rod2, gear_ratio=100.0, resistance_ohm=1.0
        )


def test_inverse_rejects_too_large_back_emf() -> None:
    thigh, shank = default_links()
    preset = PRESETS["amiri2019:knee"]
    alpha = preset.den / preset.a1
    beta = preset.b / preset.a1
    kb = 1.01 * (alpha[2] - alpha[3] / alpha[1]) / (beta * 100.0)
    with pytest.raises(PlantError, match="back-EMF"):
        physical_from_joint_model(
            preset,
            "knee",
            thigh,
            shank,
            gear_ratio=100.0,
            resistance_ohm=1.0,
            back_emf_v_s_per_rad=kb,
        )


def test_inverse_rejects_bad_arguments() -> None:
    thigh, shank = default_links()
    preset = PRESETS["amiri2019:knee"]
    with pytest.raises(PlantError, match="gear_ratio"):
        physical_from_joint_model(preset, "knee", thigh, shank, gear_ratio=0.0, resistance_ohm=1.0)
    with pytest.raises(PlantError, match="joint"):
        physical_from_joint_model(
            preset,
            "elbow",  # type: ignore[arg-type]
            thigh,
            shank,
            gear_ratio=100.0,
            resistance_ohm=1.0,
        )


def test_physical_forward_inverse_forward_recovers_motor() -> None:
    """Starting from a motor with Kb > 0: inverse(forward(motor)) is the same motor."""
    model = joint_model_from_physical(MOTOR, THIGH, SHANK, "knee")
    again = physical_from_joint_model(
        model,
        "knee",
        THIGH,
        SHANK,
        gear_ratio=MOTOR.gear_ratio,
        resistance_ohm=MOTOR.resistance_ohm,
        back_emf_v_s_per_rad=MOTOR.back_emf_v_s_per_rad,
    )
    for name, value in MOTOR.__dict__.items():
        assert getattr(again, name) == pytest.approx(value, rel=1e-8), name


def test_wearer_links_compose_de_leva_segments_with_the_exoskeleton() -> None:
    # By hand for an 80 kg wearer, thigh 0.45 m, shank 0.43 m (de Leva 1996, male: thigh
    # 14.16 % of the mass, CoM at 40.95 %, radius of gyration 32.9 %; shank 4.33 %, 44.59 %,
    # 25.5 %), plus a 1.2 kg / 0.5 kg uniform link and a 1.5 kg actuator at the knee.
    from imrac.plants import wearer_links

    thigh, shank = wearer_links(80.0, 0.45, 0.43)
    mh, lt = 0.1416 * 80, 0.45
    parts = [(mh, 0.4095 * lt, mh * (0.329 * lt) ** 2), (1.2, lt / 2, 1.2 * lt**2 / 12),
             (1.5, lt, 0.0)]  # fmt: skip
    m = sum(p[0] for p in parts)
    about_hip = sum(p[2] + p[0] * p[1] ** 2 for p in parts)
    assert thigh.mass_kg == pytest.approx(m) and thigh.length_m == lt
    assert thigh.com_m == pytest.approx(sum(p[0] * p[1] for p in parts) / m)
    assert thigh.inertia_about_joint == pytest.approx(about_hip)
    ms, ls = 0.0433 * 80, 0.43
    assert shank.mass_kg == pytest.approx(ms + 0.5)
    about_knee = ms * (0.255 * ls) ** 2 + ms * (0.4459 * ls) ** 2 + 0.5 * ls**2 / 3
    assert shank.inertia_about_joint == pytest.approx(about_knee)
    # The documented default wearer (60 kg, 0.42 m, 0.40 m) is default_links(), rounded.
    for got, ref in zip(wearer_links(60.0, 0.42, 0.40), default_links(), strict=True):
        assert got.mass_kg == pytest.approx(ref.mass_kg, abs=0.05)
        assert got.com_m == pytest.approx(ref.com_m, abs=5e-4)
        assert got.inertia_kgm2 == pytest.approx(ref.inertia_kgm2, abs=2e-3)
    with pytest.raises(PlantError, match="body_mass_kg"):
        wearer_links(-1.0, 0.4, 0.4)


def test_body_models_give_the_identified_models_back_on_the_default_wearer() -> None:
    from imrac.plants import PRESETS, body_models, wearer_links

    same = body_models("amiri2023:hip", "amiri2023:knee", wearer_links(60.0, 0.42, 0.40))
    for j in ("hip", "knee"):
        ref = PRESETS[f"amiri2023:{j}"]
        # default_links() is the same wearer rounded to 3 digits: the models agree to ~0.5 %.
        np.testing.assert_allclose(same[j].den, ref.den, rtol=5e-3)
        np.testing.assert_allclose(same[j].num, ref.num, rtol=5e-3)
    # A taller, heavier patient: more inertia about both joints (lower b / a1), and a lower
    # pendulum frequency of the shank (a4 / a1 = (R / L) Kg / J, the motor's R / L the same,
    # Kg / J = g m c / (I + m c^2) falls as the shank gets longer).
    big = body_models("amiri2023:hip", "amiri2023:knee", wearer_links(95.0, 0.47, 0.45))
    for j in ("hip", "knee"):
        assert big[j].b < same[j].b
    assert big["knee"].a1 == same["knee"].a1 and big["knee"].a4 < same["knee"].a4
