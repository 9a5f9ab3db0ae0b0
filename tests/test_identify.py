"""System identification: known plants identified back from records they generated."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from imrac.identify import (
    IdentificationData,
    IdentificationError,
    ModelStructure,
    fit_percent,
    identify,
    parse_identification_csv,
)
from imrac.identify._excite import ExcitationPlayer, excitation_signal
from imrac.plants import PRESETS, ActuatorChain, LegModel, SensorChain, virtual_leg
from imrac.sim import simulate_loop

DT = 1e-3


def scipy_response(num: list[float], den: list[float], u: np.ndarray) -> np.ndarray:
    """Independent reference: scipy's own ZOH discretisation and lfilter."""
    bd, ad, _ = scipy.signal.cont2discrete((num, den), DT, method="zoh")
    return scipy.signal.lfilter(np.ravel(bd), ad, u)


def record(name: str, seconds: float = 20.0, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    m = PRESETS[name]
    u = excitation_signal("prbs", 0.05, seconds, DT, np.random.default_rng(seed), bit_s=0.1)
    return u, scipy_response([m.b], list(m.den), u)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("method", ["oe", "arx"])
def test_noise_free_presets_come_back_to_1e6(name: str, method: str) -> None:
    m = PRESETS[name]
    u, y = record(name)
    r = identify(IdentificationData(np.arange(u.size) * DT, u, y), method=method)
    true = np.concatenate([[m.b], m.den])
    got = np.concatenate([[r.b], r.a])
    np.testing.assert_allclose(got, true, rtol=1e-6)
    assert r.a[0] == 0.001 and r.stable
    assert r.fit_pct > 99.999 and r.fit_validation_pct is not None


@pytest.mark.parametrize("method", ["ga", "pso", "de"])
def test_population_searches_then_polish_recover_the_plant(method: str) -> None:
    m = PRESETS["amiri2023:knee"]
    u, y = record("amiri2023:knee", seconds=10.0)
    r = identify(
        IdentificationData(np.arange(u.size) * DT, u, y), method=method,
        rng=np.random.default_rng(3),
    )  # fmt: skip
    np.testing.assert_allclose(np.concatenate([[r.b], r.a]), [m.b, *m.den], rtol=1e-6)
    assert r.details["evaluations"] > 100


def test_scale_choices_describe_the_same_model() -> None:
    u, y = record("amiri2019:hip", seconds=10.0)
    d = IdentificationData(np.arange(u.size) * DT, u, y)
    papers = identify(d, ModelStructure(order=3, fix_a1=0.001))
    free = identify(d, ModelStructure(order=3, fix_a1=None))
    assert free.a[-1] == pytest.approx(1.0)  # the scale: constant term 1, b = static gain
    c = papers.a[-1]
    np.testing.assert_allclose(free.a * c, papers.a, rtol=1e-8)
    assert free.b == pytest.approx(papers.b / c, rel=1e-8)


def test_orders_compared() -> None:
    u, y = record("amiri2023:hip", seconds=10.0)
    d = IdentificationData(np.arange(u.size) * DT, u, y)
    fits = {n: identify(d, ModelStructure(order=n)).fit_pct for n in (1, 2, 3, 4)}
    assert fits[3] > 99.999  # the true order
    assert fits[1] < fits[2] < 99.9  # too low an order cannot follow the data
    assert fits[4] > 99.99  # an extra pole is allowed but buys nothing
    assert identify(d, ModelStructure(order=4)).a.size == 5


def test_noisy_quantised_delayed_linear_record() -> None:
    # The preset through the full chain: 8-bit PWM, 8192-count encoder, 2e-4 rad noise, one
    # sample of delay.  Tolerances: validation fit >= 90 %; step response within 5 % NRMSE.
    m = PRESETS["amiri2023:hip"]
    from imrac.sim import ZOHPlant

    u = excitation_signal("prbs", 0.047, 30.0, DT, np.random.default_rng(4), bit_s=0.2)
    rec = simulate_loop(
        ZOHPlant(m, DT), ExcitationPlayer(u, 0, 1, DT), np.zeros((u.size, 1)),
        actuator=ActuatorChain(),
        sensor=SensorChain(counts_per_rev=8192, noise_std_rad=2e-4, delay_samples=1),
        rng=np.random.default_rng(2),
    )  # fmt: skip
    v, y = rec.voltage[:, 0, 0], rec.measured[:, 0, 0]
    r = identify(IdentificationData(np.arange(u.size) * DT, v, y), validate=0.3)
    assert r.fit_pct >= 90.0
    step = np.ones(4000)
    truth = scipy_response([m.b], list(m.den), step)
    ident = scipy_response([r.b], list(r.a), step)
    assert fit_percent(truth, ident) >= 95.0
    assert np.all(r.ci95_a[1:] > 0) and np.isfinite(r.ci95_b)
    # The static gain and the dominant (slow) pole pair come back within 1 %.  The one-sample
    # delay is outside the model structure: the fit absorbs it by slowing the fast electrical
    # pole (229 -> ~186 rad/s), which with a1 fixed at 0.001 scales a2..a4 as well.
    assert r.b / r.a[-1] == pytest.approx(m.b / m.den[-1], rel=0.01)
    slow_true = sorted(np.roots(m.den), key=abs)[0]
    slow_id = sorted(np.roots(r.a), key=abs)[0]
    assert abs(slow_id - slow_true) < 0.01 * abs(slow_true)


def _leg_record(joint: int, amp: float, pwm: int | None, seed: int = 5) -> tuple:
    hip, knee = PRESETS["amiri2023:hip"], PRESETS["amiri2023:knee"]
    stepper = LegModel(virtual_leg(hip, knee)).discretize(DT)
    off = amp if joint == 1 else 0.0  # the knee cannot extend past 0: excite it one-sided
    u = excitation_signal("prbs", amp, 30.0, DT, np.random.default_rng(seed), offset_v=off,
                          bit_s=0.2)  # fmt: skip
    noisy = pwm is not None
    rec = simulate_loop(
        stepper, ExcitationPlayer(u, joint, 2, DT), np.zeros((u.size, 2)),
        actuator=ActuatorChain(pwm_bits=pwm),
        sensor=SensorChain(counts_per_rev=8192 if noisy else None,
                           noise_std_rad=2e-4 if noisy else 0.0, delay_samples=1 if noisy else 0),
        rng=np.random.default_rng(2),
    )  # fmt: skip
    # The leg's own small-signal step response (noise-free, same amplitude) is the truth the
    # identified model is judged against: with the other joint free to swing, the coupled leg
    # is not the single-joint model of the preset.
    step = np.zeros((4000, 2))
    step_player = ExcitationPlayer(np.full(4000, amp), joint, 2, DT)
    truth = simulate_loop(stepper, step_player, step, actuator=ActuatorChain.ideal(),
                          sensor=SensorChain()).angle[:, 0, joint] / amp  # fmt: skip
    return rec.voltage[:, 0, joint], rec.measured[:, 0, joint], truth


def test_nonlinear_virtual_exoskeleton_hip_with_full_chain() -> None:
    v, y, truth = _leg_record(0, 0.047, pwm=8)  # one PWM step: ±0.047 V
    r = identify(IdentificationData(np.arange(v.size) * DT, v, y), validate=0.3)
    assert r.fit_pct >= 90.0 and r.stable
    ident = scipy_response([r.b], list(r.a), np.ones(truth.size))
    assert fit_percent(truth, ident) >= 80.0


def test_nonlinear_virtual_exoskeleton_knee_continuous_voltage() -> None:
    # One 8-bit PWM step (0.047 V) moves the papers' knee model by 0.7 rad at steady state
    # (DC gain 15 rad/V): too coarse to stay in the small-signal range.  With a continuous
    # voltage the knee comes back like the hip.
    v, y, truth = _leg_record(1, 0.005, pwm=None)
    r = identify(IdentificationData(np.arange(v.size) * DT, v, y), validate=0.3)
    assert r.fit_pct >= 90.0
    ident = scipy_response([r.b], list(r.a), np.ones(truth.size))
    assert fit_percent(truth, ident) >= 80.0


def test_residual_analysis_white_for_white_noise_only() -> None:
    u, y = record("amiri2023:hip", seconds=20.0, seed=7)
    noisy = y + np.random.default_rng(0).normal(0.0, 0.01 * np.std(y), y.size)
    r = identify(IdentificationData(np.arange(u.size) * DT, u, noisy))
    assert r.residuals.whiteness_share_outside <= 0.1
    assert r.residuals.xcorr_share_outside <= 0.1
    # A wrong (first-order) model leaves structure in the residual.
    low = identify(IdentificationData(np.arange(u.size) * DT, u, noisy), ModelStructure(order=1))
    assert low.residuals.whiteness_share_outside > 0.5


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t, u, y: (t[::-1].copy(), u, y), "strictly increasing"),
        (lambda t, u, y: (np.concatenate([t[:500], t[500:] + 0.1]), u, y), "uniformly sampled"),
        (lambda t, u, y: (t, np.where(np.arange(u.size) == 9, np.nan, u), y), "not finite"),
        (lambda t, u, y: (t, np.ones_like(u), y), "constant"),
        (lambda t, u, y: (t, np.sign(u + 1e-9) * 12.0, y), "saturated"),
        (lambda t, u, y: (t[:100], u[:100], y[:100]), "too short"),
        (lambda t, u, y: (t, u, np.zeros_like(y)), "never changes"),
    ],
)
def test_bad_records_refused(mutate: object, message: str) -> None:
    u, y = record("amiri2023:hip", seconds=2.0)
    t = np.arange(u.size) * DT
    with pytest.raises(IdentificationError, match=message):
        IdentificationData(*mutate(t, u, y))  # type: ignore[operator]


def test_csv_parsing_degrees_and_duty() -> None:
    u, y = record("amiri2023:hip", seconds=1.0)
    rows = [f"{k * DT:.6f},{u[k]:.9f},{np.degrees(y[k]):.12f}" for k in range(u.size)]
    d = parse_identification_csv("# a comment\nt_s,voltage_v,angle_deg\n" + "\n".join(rows))
    np.testing.assert_allclose(d.angle_rad, y, atol=1e-12)
    duty = "t_s,duty,direction,angle_rad\n" + "\n".join(
        f"{k * DT:.6f},{128 if u[k] > 0 else 64},{0 if u[k] > 0 else 1},{y[k]}"
        for k in range(u.size)
    )
    d2 = parse_identification_csv(duty)
    assert set(np.round(d2.voltage_v, 6)) <= {
        round(128 / 255 * 12, 6),
        round(-64 / 255 * 12, 6),
        0.0,
    }
    with pytest.raises(IdentificationError, match="angle_rad or angle_deg"):
        parse_identification_csv("t_s,voltage_v,theta\n0,1,2")
    with pytest.raises(IdentificationError, match="line 3"):
        parse_identification_csv("t_s,voltage_v,angle_rad\n0,1,2\n0.001,x,3")


def test_validation_share_checked() -> None:
    u, y = record("amiri2023:hip", seconds=1.0)
    d = IdentificationData(np.arange(u.size) * DT, u, y)
    with pytest.raises(IdentificationError, match="validation share"):
        identify(d, validate=1.0)
    with pytest.raises(IdentificationError, match="unknown method"):
        identify(d, method="magic")


def test_identified_model_is_a_plant() -> None:
    u, y = record("amiri2023:knee", seconds=5.0)
    r = identify(IdentificationData(np.arange(u.size) * DT, u, y))
    jm = r.to_joint_model("knee-id")
    assert jm.b == pytest.approx(PRESETS["amiri2023:knee"].b, rel=1e-6)
    with pytest.raises(IdentificationError, match="third order"):
        identify(IdentificationData(np.arange(u.size) * DT, u, y),
                 ModelStructure(order=2)).to_joint_model()  # fmt: skip
