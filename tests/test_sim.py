"""The simulation engine against independent oracles (python-control, scipy, closed forms)."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from imrac.control import PD, PID
from imrac.plants import PRESETS, ActuatorChain, SensorChain, as_plant_batch
from imrac.sim import (
    ZOHPlant,
    closed_loop,
    sample_times,
    sampled_loop_poles,
    sampled_loop_radius,
    simulate_loop,
    step_costs,
    step_response,
)
from imrac.sim._closed_loop import SimulationError

from .conftest import random_plants

T_END = 10.0
DT = 1e-3


def _ctrl_tf(kind: str, g: tuple[float, ...]) -> control.TransferFunction:
    if kind == "pd":
        k, lam = g
        return control.tf([k * lam, k], [1.0])
    kp, ki, kd = g
    return control.tf([kd, kp, ki], [1.0, 0.0])


def _random_cases(seed: int, n: int) -> list[tuple[object, str, tuple[float, ...]]]:
    """Random plants and gain sets whose closed loop python-control calls stable."""
    rng = np.random.default_rng(seed)
    cases: list[tuple[object, str, tuple[float, ...]]] = []
    while len(cases) < n:
        (p,) = random_plants(rng, 1)
        kind = "pd" if rng.random() < 0.5 else "pid"
        g: tuple[float, ...]
        if kind == "pd":
            g = (float(rng.uniform(0.1, 5.0)), float(rng.uniform(0.05, 5.0)))
        else:
            g = tuple(float(v) for v in rng.uniform([0.1, 0.05, 0.01], [6.0, 8.0, 0.5]))
        G = control.tf([p.b], p.den)
        T = control.feedback(_ctrl_tf(kind, g) * G, 1)
        if np.all(np.real(control.poles(T)) < -0.3):  # decays within the horizon
            cases.append((p, kind, g))
    return cases


@pytest.mark.parametrize("case", _random_cases(1, 12), ids=lambda c: f"{c[1]}")
def test_continuous_step_matches_python_control(
    case: tuple[object, str, tuple[float, ...]],
) -> None:
    plant, kind, g = case
    ctrl = PD(*g) if kind == "pd" else PID(*g)
    t = sample_times(T_END, DT)
    resp = step_response(plant, ctrl, t_end=T_END, dt=DT)
    G = control.tf([plant.b], plant.den)  # type: ignore[attr-defined]
    ref = control.step_response(control.feedback(_ctrl_tf(kind, g) * G, 1), T=t)
    y_ref = np.asarray(ref.outputs)
    err = np.max(np.abs(resp.outputs[0] - y_ref)) / np.max(np.abs(y_ref))
    assert err < 1e-9
    assert bool(resp.stable[0])


def test_batch_equals_one_by_one_and_scipy() -> None:
    cases = _random_cases(2, 6)
    plants = [c[0] for c in cases]
    rng = np.random.default_rng(3)
    K = rng.uniform(0.2, 3.0, len(plants))
    lam = rng.uniform(0.1, 2.0, len(plants))
    batch = step_response(plants, PD(K, lam), t_end=5.0, dt=DT)
    t = sample_times(5.0, DT)
    for i, p in enumerate(plants):
        num = np.polymul([K[i] * lam[i], K[i]], [p.b])  # type: ignore[attr-defined]
        den = np.polyadd(p.den, num)  # type: ignore[attr-defined]
        assert bool(batch.stable[i]) == bool(np.all(np.roots(den).real < 0))
        _, y = scipy.signal.step((num, den), T=t)
        if batch.stable[i]:
            assert np.max(np.abs(batch.outputs[i] - y)) <= 1e-9 * np.max(np.abs(y))
    assert batch.stable.sum() >= 3  # the comparison above really ran


def test_accepts_python_control_transfer_function() -> None:
    p = PRESETS["amiri2023:hip"]
    G = control.tf([p.b], p.den)
    a = step_response(G, PD(1.6017, 2.1741))
    b = step_response(p, PD(1.6017, 2.1741))
    np.testing.assert_allclose(a.outputs, b.outputs, rtol=0, atol=1e-15)


def test_zoh_plant_samples_equal_continuous_step(preset: object) -> None:
    # Open loop, constant 1 V: the ZOH samples must be the continuous response exactly.
    plant = ZOHPlant(preset, DT)
    x = plant.initial_state(1)
    t = sample_times(3.0, DT)
    y = np.empty(t.size)
    for k in range(t.size):
        y[k] = plant.output(x)[0, 0]
        x = plant.step(x, np.ones((1, 1)))
    _, y_ref = scipy.signal.step(([preset.b], preset.den), T=t)  # type: ignore[attr-defined]
    assert np.max(np.abs(y - y_ref)) <= 1e-9 * np.max(np.abs(y_ref))


def test_zoh_torque_channel_matches_transfer_function() -> None:
    p = PRESETS["amiri2023:knee"]
    c = np.array([0.002, 0.5])  # (c1 s + c0) torque numerator
    plant = ZOHPlant(p, DT, torque_num=c)
    t = sample_times(2.0, DT)
    x = plant.initial_state(1)
    y = np.empty(t.size)
    for k in range(t.size):
        y[k] = plant.output(x)[0, 0]
        x = plant.step(x, np.zeros((1, 1)), torque=np.ones((1, 1)))
    _, y_ref = scipy.signal.step((c, p.den), T=t)
    assert np.max(np.abs(y - y_ref)) <= 1e-9 * np.max(np.abs(y_ref))
    with pytest.raises(ValueError, match="torque channel"):
        ZOHPlant(p, DT).step(x, np.zeros((1, 1)), torque=np.ones((1, 1)))


@pytest.mark.parametrize("kind", ["pd", "pid"])
def test_sampled_loop_poles_match_python_control(kind: str) -> None:
    p = PRESETS["amiri2023:hip"] if kind == "pd" else PRESETS["amiri2019:hip"]
    dt, tf_ = 1e-3, 2e-3
    if kind == "pd":
        ctrl: PD | PID = PD(1.6017, 2.1741, dt=dt, derivative_filter_s=tf_)
    else:
        ctrl = PID(5.2522, 9.9557, 0.3898, dt=dt, derivative_filter_s=tf_)
    kp, ki, kd = (float(g[0]) for g in ctrl.gains)
    z = control.tf([1.0, 0.0], [1.0], dt)
    # Discrete PID of imrac.control.pid_step written as a z-transfer function by hand.
    Cz = kp + ki * dt * z / (z - 1) + kd * (z - 1) / ((tf_ + dt) * z - tf_)
    if kind == "pd":
        Cz = kp + kd * (z - 1) / ((tf_ + dt) * z - tf_)
    Gz = control.c2d(control.tf([p.b], p.den), dt, method="zoh")
    ref = np.sort_complex(control.poles(control.feedback(Cz * Gz, 1)))
    ours = sampled_loop_poles(ZOHPlant(p, dt), ctrl)[0]
    ours = ours[np.abs(ours) > 1e-9]  # structural zeros of the probed state (unused states)
    ours = np.sort_complex(ours)
    ref = ref[np.abs(ref) > 1e-9]
    assert ours.shape == ref.shape
    np.testing.assert_allclose(ours, ref, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_loop_radius_matches_scipy_characteristic_polynomial(delay: int) -> None:
    # max |z| of the 1 kHz PD loop from scipy's ZOH plant and the discrete PD written by hand:
    # C(z) = K + K Λ (z − 1)/((Tf + dt) z − Tf), the measurement delayed by z^-delay.
    p = PRESETS["amiri2023:knee"]
    dt, tf_ = 1e-3, 2e-3
    gains = np.array([[2.7663, 8.9214], [6.9391, 22.4260], [0.5, 0.02]])
    nz, dz, _ = scipy.signal.cont2discrete(([p.b], p.den), dt, method="zoh")
    nz = np.trim_zeros(np.ravel(nz), "f")
    ref = []
    for k, lam in gains:
        den_c = np.array([tf_ + dt, -tf_])
        num_c = np.polyadd(k * den_c, k * lam * np.array([1.0, -1.0]))
        plant_side = np.polymul(np.polymul(den_c, np.ravel(dz)), [1.0] + [0.0] * delay)
        ref.append(float(np.max(np.abs(np.roots(np.polyadd(plant_side, np.polymul(num_c, nz)))))))
    ctrl = PD(gains[:, 0], gains[:, 1], dt=dt, derivative_filter_s=tf_)
    ours = sampled_loop_radius(ZOHPlant(as_plant_batch(p).broadcast_to(3), dt), ctrl,
                               delay_samples=delay)  # fmt: skip
    assert ours.shape == (3,)
    np.testing.assert_allclose(ours, ref, rtol=1e-7)
    assert ours[1] > 1.0 > ours[2]  # the printed PSO gains are unstable at 1 kHz


@pytest.mark.parametrize("delay", [0, 2])
def test_sampled_time_response_matches_python_control_discrete_loop(delay: int) -> None:
    # Ideal actuator: the sampled loop is linear, so python-control's discrete closed loop
    # (c2d ZOH plant, hand-written C(z), z^-d sensor delay) must give the same samples.
    p = PRESETS["amiri2019:knee"]
    dt, tf_ = 1e-3, 2e-3
    kp, ki, kd = 2.1933, 3.9952, 0.1823
    z = control.tf([1.0, 0.0], [1.0], dt)
    Cz = kp + ki * dt * z / (z - 1) + kd * (z - 1) / ((tf_ + dt) * z - tf_)
    Gz = control.c2d(control.tf([p.b], p.den), dt, method="zoh")
    H = control.tf([1.0], [1.0] + [0.0] * delay, dt) if delay else 1
    # In state space: the polynomial (tf) form of this 7th-order loop loses ~1e-8 to
    # conditioning of the clustered poles near z = 1.
    T = control.feedback(control.ss(Cz) * control.ss(Gz), control.ss(H) if delay else 1)
    t = sample_times(2.0, dt)
    y_ref = np.asarray(control.step_response(T, T=t).outputs)
    r = step_response(
        p, PID(kp, ki, kd, derivative_filter_s=tf_), t_end=2.0, dt=dt, view="sampled",
        actuator=ActuatorChain.ideal(), sensor=SensorChain(delay_samples=delay),
    )  # fmt: skip
    assert np.max(np.abs(r.outputs[0] - y_ref)) <= 1e-8 * np.max(np.abs(y_ref))


def test_sampled_loop_converges_to_continuous_as_dt_shrinks() -> None:
    p = PRESETS["amiri2019:knee"]
    ctrl = PID(2.1933, 3.9952, 0.1823, derivative_filter_s=0.0)
    cont = step_response(p, ctrl, t_end=5.0, dt=1e-4)
    samp = step_response(
        p, ctrl, t_end=5.0, dt=1e-4, view="sampled", actuator=ActuatorChain.ideal()
    )
    assert np.max(np.abs(samp.outputs - cont.outputs)) < 5e-3
    coarse = step_response(
        p, ctrl, t_end=5.0, dt=1e-2, view="sampled", actuator=ActuatorChain.ideal()
    )
    # ... and the gap grows with the period (the test can fail both ways).
    cont_c = step_response(p, ctrl, t_end=5.0, dt=1e-2)
    assert np.max(np.abs(coarse.outputs - cont_c.outputs)) > np.max(
        np.abs(samp.outputs - cont.outputs)
    )


def test_itae_matches_trapezoid_of_python_control_response() -> None:
    p = PRESETS["amiri2023:hip"]
    K = np.array([1.6017, 5.3422, 0.8])
    lam = np.array([2.1741, 19.9215, 1.0])
    cost, stable = step_costs(p, PD(K, lam), criterion="itae", t_end=T_END, dt=DT)
    t = sample_times(T_END, DT)
    for i in range(3):
        G = control.tf([p.b], p.den)
        y = np.asarray(
            control.step_response(
                control.feedback(_ctrl_tf("pd", (K[i], lam[i])) * G, 1), T=t
            ).outputs
        )
        ref = scipy.integrate.trapezoid(t * np.abs(1 - y), t)
        assert cost[i] == pytest.approx(ref, rel=1e-9)
    assert stable.all()


def test_ise_matches_lyapunov_closed_form() -> None:
    # PID: type-1 loop, e(s) = a(s)/den_cl(s) is strictly proper; ISE = C X C^T with
    # A X + X A^T + B B^T = 0 (independent of the engine: scipy's Lyapunov solver).
    p = PRESETS["amiri2019:knee"]
    kp, ki, kd = 2.1933, 3.9952, 0.1823
    loop = closed_loop(p, PID(kp, ki, kd))
    # e(s) = (den - num) / (s den) and den - num = s a(s) for the PID loop.
    e_num = p.den
    A, B, C, _ = scipy.signal.tf2ss(e_num, loop.den[0])
    X = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    ise_exact = float((C @ X @ C.T)[0, 0])
    cost, _ = step_costs(p, PID(kp, ki, kd), criterion="ise", t_end=40.0, dt=1e-3)
    assert cost[0] == pytest.approx(ise_exact, rel=1e-5)


def test_unstable_loop_is_flagged_and_costed() -> None:
    p = PRESETS["amiri2019:hip"]
    # Ultimate gain of a P loop on this plant ~ (a2 a3/a1 - a4)/b ~ 26.5: K = 100 is unstable.
    ctrl = PD(np.array([1.0, 100.0]), np.array([0.0, 0.0]))
    cost, stable = step_costs(p, ctrl, unstable_cost=1e6)
    G = control.tf([p.b], p.den)
    assert not np.all(np.real(control.poles(control.feedback(100.0 * G, 1))) < 0)
    assert stable.tolist() == [True, False]
    assert cost[1] == 1e6 and np.isfinite(cost[0])
    resp = step_response(p, ctrl, t_end=2.0)
    d = resp.info().to_dict(1)
    assert d["stable"] is False and d["rise_time_s"] is None and d["itae"] is None


def test_plant_and_gain_batches_broadcast() -> None:
    plants = as_plant_batch([PRESETS["amiri2023:hip"], PRESETS["amiri2023:knee"]])
    r = step_response(plants, PD(2.0, 1.0), t_end=1.0)
    assert r.outputs.shape == (2, 1001)
    r2 = step_response(PRESETS["amiri2023:hip"], PD([1.0, 2.0, 3.0], 1.0), t_end=1.0)
    assert r2.outputs.shape == (3, 1001)
    with pytest.raises(Exception, match="broadcast"):
        step_response(plants, PD([1.0, 2.0, 3.0], 1.0), t_end=1.0)


@pytest.mark.parametrize(
    ("t_end", "dt", "msg"),
    [(10.0, 0.0, "dt"), (10.0, -1e-3, "dt"), (1.0, 2.0, "longer"), (0.0, 1e-3, "t_end")],
)
def test_bad_timing_is_refused(t_end: float, dt: float, msg: str) -> None:
    with pytest.raises(SimulationError, match=msg):
        step_response("amiri2023:hip", PD(1.0, 1.0), t_end=t_end, dt=dt)


def test_same_seed_same_noisy_rollout() -> None:
    p = PRESETS["amiri2023:knee"]
    sensor = SensorChain(counts_per_rev=4096, noise_std_rad=1e-3, delay_samples=2)

    def run(seed: int) -> np.ndarray:
        return step_response(
            p, PD(2.7663, 8.9214), t_end=1.0, view="sampled", sensor=sensor,
            rng=np.random.default_rng(seed),
        ).outputs  # fmt: skip

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0


def test_saturation_limits_applied_voltage() -> None:
    p = PRESETS["amiri2023:hip"]
    r = step_response(p, PD(5.3422, 19.9215), t_end=2.0, view="sampled")
    assert r.inputs is not None
    assert np.max(np.abs(r.inputs)) <= 12.0 + 1e-12
    # the first command wants far more than 12 V (derivative kick), so the limit was active
    assert np.max(np.abs(r.inputs)) == pytest.approx(12.0)


def test_sensor_delay_shifts_measurement_exactly() -> None:
    plant = ZOHPlant(PRESETS["amiri2023:hip"], DT)
    ref = np.ones(50)
    rec = simulate_loop(
        plant,
        PD(1.0, 0.5),
        ref,
        actuator=ActuatorChain.ideal(),
        sensor=SensorChain(delay_samples=3),
    )
    assert rec.command.shape == (50, 1, 1)
    np.testing.assert_array_equal(rec.measured[:3], 0.0)
    np.testing.assert_array_equal(rec.measured[3:], rec.angle[:-3])
    assert np.max(np.abs(rec.angle)) > 0


def test_per_joint_controllers_on_linear_joints_equal_single_joint_runs() -> None:
    from imrac.control import PerJoint
    from imrac.sim import LinearJoints

    hip, knee = PRESETS["amiri2023:hip"], PRESETS["amiri2023:knee"]
    t = np.arange(2000) * DT
    ref = np.column_stack([0.3 * np.sin(2 * np.pi * t / 2.5), 0.5 * np.sin(2 * np.pi * t / 2.5)])
    two = simulate_loop(
        LinearJoints([hip, knee], DT),
        PerJoint([PD(5.3422, 19.9215), PD(2.7663, 8.9214)]),
        ref,
    )
    h = simulate_loop(ZOHPlant(hip, DT), PD(5.3422, 19.9215), ref[:, 0])
    k = simulate_loop(ZOHPlant(knee, DT), PD(2.7663, 8.9214), ref[:, 1])
    np.testing.assert_allclose(two.angle[:, 0, 0], h.angle[:, 0, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(two.angle[:, 0, 1], k.angle[:, 0, 0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(two.voltage[:, 0, 1], k.voltage[:, 0, 0], rtol=1e-12, atol=1e-15)


def test_result_objects_export_to_pandas_and_tracking() -> None:
    r = step_response(PRESETS["amiri2023:hip"], PD([1.6017, 5.3422], [2.1741, 19.9215]), t_end=1.0)
    df = r.to_pandas()
    assert len(df) == 2 * 1001 and set(df.columns) >= {"time_s", "response", "angle_rad"}
    np.testing.assert_array_equal(df["angle_rad"].to_numpy()[:1001], r.outputs[0])
    t = np.arange(500) * DT
    rec = simulate_loop(ZOHPlant(PRESETS["amiri2023:knee"], DT), PD(2.7663, 8.9214), np.sin(t))
    wide = rec.to_pandas()
    np.testing.assert_array_equal(wide["angle_rad_0"].to_numpy(), rec.angle[:, 0, 0])
    tm = rec.tracking()
    e = np.sin(t) - rec.angle[:, 0, 0]
    assert float(tm.me[0, 0]) == pytest.approx(np.max(np.abs(e)))
    assert float(tm.rms[0, 0]) == pytest.approx(np.sqrt(np.mean(e**2)))


def test_diverged_sampled_run_has_no_tracking_numbers() -> None:
    # K = 100 on the 2019 hip is past the ultimate gain (~26.5): the loop diverges.
    t = np.arange(3000) * DT
    with np.errstate(over="ignore", invalid="ignore"):
        rec = simulate_loop(
            ZOHPlant(PRESETS["amiri2019:hip"], DT), PD(100.0, 0.0, u_max=None),
            0.1 * np.ones(t.size),
            actuator=ActuatorChain.ideal(),
        )  # fmt: skip
    tm = rec.tracking()
    assert bool(rec.diverged()[0, 0]) and not bool(tm.stable[0, 0])
    assert tm.to_dict(0) == {"me": [None], "ae": [None], "rms": [None], "stable": [False]}
    ok = simulate_loop(ZOHPlant(PRESETS["amiri2019:hip"], DT), PD(1.0, 0.2), 0.1 * np.ones(500))
    assert bool(ok.tracking().stable[0, 0])


def test_pid_with_zero_ki_is_the_pd_loop_and_stable() -> None:
    # s cancels in C G/(1 + C G) when Ki = 0: the loop is the PD loop (python-control agrees).
    p = PRESETS["amiri2023:hip"]
    pid = step_response(p, PID([1.6017, 1.6017], [0.0, 1.0], [1.6017 * 2.1741] * 2))
    pd = step_response(p, PD(1.6017, 2.1741))
    assert pid.stable.tolist() == [True, True]
    np.testing.assert_allclose(pid.outputs[0], pd.outputs[0], rtol=0, atol=1e-12)
    assert float(pid.final_value[0]) == pytest.approx(float(pd.final_value[0]), rel=1e-12)
    G = control.tf([p.b], p.den)
    ref = control.minreal(
        control.feedback(control.tf([1.6017 * 2.1741, 1.6017, 0], [1, 0]) * G, 1), verbose=False
    )
    finite = pid.poles[0][np.isfinite(pid.poles[0])]
    np.testing.assert_allclose(
        np.sort_complex(finite), np.sort_complex(control.poles(ref)), rtol=1e-9
    )
    cost, stable = step_costs(p, PID(1.6017, 0.0, 1.6017 * 2.1741))
    assert bool(stable[0]) and np.isfinite(cost[0])


def test_sampled_view_ties_anti_windup_to_the_actuator() -> None:
    # Ideal actuator: nothing saturates, so the integral must never be held; the sampled
    # loop then converges to the continuous one as in the no-limit case.
    p = PRESETS["amiri2019:hip"]
    ctrl = PID(20.0, 40.0, 0.39, derivative_filter_s=0.0)
    cont = step_response(p, ctrl, t_end=3.0, dt=1e-4)
    samp = step_response(
        p, ctrl, t_end=3.0, dt=1e-4, view="sampled", actuator=ActuatorChain.ideal()
    )
    assert float(samp.info().itae[0]) == pytest.approx(float(cont.info().itae[0]), rel=2e-2)


def test_sampled_final_value_is_the_equilibrium_not_the_last_sample() -> None:
    # A slow PI loop still rising at t_end: the last sample is not where it settles.
    p = PRESETS["amiri2019:hip"]
    r = step_response(
        p, PID(0.1, 0.3, 0.0), t_end=2.0, view="sampled", actuator=ActuatorChain(pwm_bits=None)
    )
    assert float(r.final_value[0]) == pytest.approx(1.0, rel=1e-12)
    assert r.outputs[0, -1] < 0.99
    assert r.info().to_dict(0)["settling_time_s"] is None


@pytest.mark.parametrize(("t_end", "dt"), [(1e9, 1e-3), (1.0, 1e-320), (1e308, 1e-308)])
def test_a_grid_past_the_sample_limit_is_refused_before_it_is_built(
    t_end: float, dt: float
) -> None:
    # The one check of a horizon and step (the CLI adds none): 10 million samples at most.
    from imrac.sim import MAX_SAMPLES, SimulationError, sample_times

    with pytest.raises(SimulationError, match=r"samples|dt"):
        sample_times(t_end, dt)
    assert len(sample_times(MAX_SAMPLES * 1e-3, 1e-3)) == MAX_SAMPLES + 1
