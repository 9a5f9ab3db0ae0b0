"""The controller file, the session plan and ``imrac design`` (issue 13).

The designed gains are checked against constraints they claim with independent code: the
sampled loop is rebuilt from scipy's ZOH discretisation of the joint model and the
controller's documented difference equation, and its poles come from numpy's roots of the
closed-loop characteristic polynomial.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from imrac.control import PD
from imrac.experiments import (
    ControllerSpec,
    DesignSettings,
    Exercise,
    GaitExperiment,
    SpecError,
    controller_spec,
    design_controller,
    plan_session,
)
from imrac.plants import PRESETS, preset_family
from imrac.sim import ZOHPlant, sampled_loop_margins, sampled_loop_poles


def run_cli(argv: list[str]) -> subprocess.CompletedProcess[str]:
    """``imrac argv`` in a fresh process (the design cache of the run is shared)."""
    return subprocess.run([sys.executable, "-m", "imrac.cli", *argv], capture_output=True,
                          text=True, timeout=600, check=False)  # fmt: skip


SMALL = DesignSettings(particles=8, iterations=6, n_perturbed=2, adapt_duration_s=10.0)


@pytest.fixture(scope="module")
def designed() -> ControllerSpec:
    return design_controller(preset_family("amiri2023"), SMALL).spec


def _independent_radius(model: object, K: float, lam: float, dt: float, tf: float) -> float:
    """Largest |z| of the sampled PD loop with a one-sample sensor delay, built from scipy.

    Plant: ZOH of b / (a1 s^3 + a2 s^2 + a3 s + a4) (scipy.signal.cont2discrete).
    Controller (the PID core's documented law, Ki = 0): filtered derivative
    d_k = (tf d_{k-1} + Kd (e_k - e_{k-1})) / (tf + dt), u_k = Kp e_k + d_k, i.e.
    C(z) = Kp + Kd (1 - z^-1) / (tf + dt - tf z^-1).  Sensor: y_k = theta_{k-1} (z^-1).
    Closed loop: 1 + C(z) z^-1 G(z) = 0.
    """
    m = model
    num, den, _ = signal.cont2discrete(([m.b], [m.a1, m.a2, m.a3, m.a4]), dt, method="zoh")
    gn, gd = np.trim_zeros(np.atleast_1d(np.squeeze(num)), "f"), np.squeeze(den)
    kp, kd = K, K * lam
    # C(z) = [Kp (tf + dt) z - Kp tf + Kd z - Kd] / [(tf + dt) z - tf]
    cn = np.array([kp * (tf + dt) + kd, -kp * tf - kd])
    cd = np.array([tf + dt, -tf])
    # delay z^-1: multiply the denominator by z
    char = np.polyadd(np.polymul(np.polymul(cd, gd), [1.0, 0.0]), np.polymul(cn, gn))
    return float(np.max(np.abs(np.roots(char))))


def test_designed_gains_meet_their_constraints_by_independent_code(
    designed: ControllerSpec,
) -> None:
    fig = designed.provenance["figures"]
    assert fig["feasible"]
    for j in ("hip", "knee"):
        g = designed.joints[j].gains
        r = _independent_radius(PRESETS[f"amiri2023:{j}"], g["K"], g["Lambda"], 1e-3, 2e-3)
        assert r <= SMALL.pole_radius + 1e-9
        assert r == pytest.approx(fig["joints"][j]["pole_radius"], abs=1e-6)
        assert fig["joints"][j]["gain_margin"] >= SMALL.min_gain_margin
        assert fig["joints"][j]["phase_margin_deg"] >= SMALL.min_phase_margin_deg


def test_printed_2023_gains_are_unstable_by_the_same_independent_code() -> None:
    # The reason for the design: PSO's printed hip gains (2023 Table 4) as a 1 kHz loop.
    assert _independent_radius(PRESETS["amiri2023:hip"], 5.3422, 19.9215, 1e-3, 2e-3) > 1.0


def test_gain_margin_is_the_factor_that_reaches_the_unit_circle() -> None:
    plant = ZOHPlant([PRESETS["amiri2023:hip"]], 1e-3)
    gm = float(sampled_loop_margins(plant, PD(3.0, 0.07), delay_samples=1).gain_margin[0])
    below = np.abs(sampled_loop_poles(plant, PD(3.0 * gm * 0.98, 0.07), delay_samples=1)[0, 0])
    above = np.abs(sampled_loop_poles(plant, PD(3.0 * gm * 1.02, 0.07), delay_samples=1)[0, 0])
    assert below < 1.0 < above


def test_the_file_round_trips_exactly(designed: ControllerSpec) -> None:
    text = designed.to_json()
    again = ControllerSpec.from_json(text)
    assert again.to_json() == text
    assert again == designed


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(version=99), "version 99"),
        (lambda d: d.update(format="other"), "not an imrac controller file"),
        (lambda d: d.update(extra=1), "unknown key"),
        (lambda d: d["joints"]["hip"].update(colour="red"), "unknown key"),
        (lambda d: d["joints"]["hip"]["gains"].update(K=float("inf")), "Infinity is not"),
        (lambda d: d["joints"]["hip"]["gains"].update(K=1e300), "gains.K must be a finite"),
        (lambda d: d["models"]["hip"].__setitem__(0, 30.0), "models_digest"),
        (lambda d: d["joints"]["knee"]["rates"].update(K=-1.0), "rates.K"),
        (lambda d: d.update(law="magic"), "law must be"),
    ],
)
def test_a_foreign_old_or_corrupt_file_is_refused(designed: ControllerSpec, edit, message) -> None:
    d = json.loads(designed.to_json())
    edit(d)
    with pytest.raises(SpecError, match=message):
        ControllerSpec.from_json(json.dumps(d))


def test_a_file_for_other_models_is_refused(designed: ControllerSpec) -> None:
    with pytest.raises(SpecError, match="made for models"):
        designed.check_models(preset_family("amiri2019"))


def test_one_plan_drives_the_simulator_and_the_realtime_loop_alike(
    designed: ControllerSpec,
) -> None:
    """The plan's controller gives the same first 100 commands in the simulator's batched
    step (``simulate_loop``: state (batch, joints)) and in the real-time loop's call
    (``run_realtime``: ``initial_state((4,))``, ``step(state, r (4,), y (4,))``)."""
    plan = plan_session(designed, Exercise(duration_s=1.0, amplitude=0.5))
    ctrl = plan.controller
    ref = plan.reference[:100]
    rng = np.random.default_rng(0)
    meas = ref + rng.normal(0, 1e-3, ref.shape)
    s_sim = ctrl.initial_state((1, 4))
    s_rt = ctrl.initial_state((4,))
    for k in range(100):
        u_sim, s_sim = ctrl.step(s_sim, ref[k][None, :], meas[k][None, :])
        u_rt, s_rt = ctrl.step(s_rt, ref[k], meas[k])
        np.testing.assert_array_equal(np.asarray(u_sim)[0], np.asarray(u_rt))
    assert np.any(np.asarray(u_rt) != 0.0)


def test_names_mean_what_the_docs_say(designed: ControllerSpec) -> None:
    cfg = GaitExperiment(design=designed)
    assert controller_spec(cfg, "imrac").joints["hip"].gains == designed.joints["hip"].gains
    assert controller_spec(cfg, "pd").law == "pd"
    assert controller_spec(cfg, "imrac-paper").joints["hip"].gains == {
        "K": 5.3422,
        "Lambda": 19.9215,
    }
    assert controller_spec(cfg, "mrac").joints["knee"].gains == {"K": 0.0, "Lambda": 0.0}


def test_design_cli_writes_a_file_experiment_and_run_use(tmp_path: Path) -> None:
    out = tmp_path / "c.json"
    r = run_cli(["design", "--out", str(out), "--json"])
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["controller"]["law"] == "mit-pd-2023"
    assert "search:" in r.stderr  # progress on stderr
    spec = ControllerSpec.from_json(out.read_text())
    r = run_cli(["experiment", "gait", "--controllers", "mrac,imrac-zn,imrac,pd",
                 "--controller-file", str(out), "--duration", "20", "--json"])  # fmt: skip
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["initial_gains"]["imrac"]["hip"] == spec.joints["hip"].gains
    for j in ("hip", "knee"):
        assert res["results"]["imrac"][j]["rms"] < res["results"]["mrac"][j]["rms"]
        assert res["results"]["imrac"][j]["rms"] < res["results"]["imrac-zn"][j]["rms"]
    assert res["saturated_share"]["imrac"] <= 0.05
    # The run refuses the file on other models, one line and exit 2.
    r = run_cli(["run", "--device", "virtual:amiri2019", "--controller", "imrac",
                 "--controller-file", str(out), "--duration", "0.1"])  # fmt: skip
    assert r.returncode == 2
    assert "made for models" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rate", "5"], "--rate"),
        (["--seed", "-1"], "--seed"),
        (["--out", "/proc/nope/c.json"], "--out"),
        (["--hip-model", "1,2"], "--hip-model"),
        (["--amplitude", "nan"], "--amplitude"),
    ],
)
def test_design_bad_input_is_one_line_exit_2(tmp_path: Path, args: list[str], message: str) -> None:
    r = run_cli(["design", "--out", str(tmp_path / "c.json"), *args] if "--out" not in args
                else ["design", *args])  # fmt: skip
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c.json").exists()


def test_controller_file_errors_are_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("[" * 100_000)
    r = run_cli(["experiment", "gait", "--controller-file", str(bad), "--duration", "1"])
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.splitlines()) == 1


@pytest.mark.parametrize("rate", ["1000", "500"])
def test_run_imrac_walks_the_virtual_exoskeleton(rate: str) -> None:
    """Issue 13: ``imrac run --device virtual --controller imrac``, 8 s at amplitude 0.5:
    no fault and RMS <= 0.05 rad per joint (the printed gains tripped overspeed in 50 ms)."""
    r = run_cli(["run", "--device", "virtual", "--controller", "imrac", "--rate", rate,
                 "--duration", "8", "--amplitude", "0.5", "--json"])  # fmt: skip
    rep = json.loads(r.stdout)
    assert r.returncode == 0, (rep["faults"], r.stderr)
    assert rep["final_state"] == "completed" and not rep["faults"]
    for j in ("left_hip", "left_knee", "right_hip", "right_knee"):
        assert rep["tracking"]["joints"][j]["rms"] <= 0.05


def test_gains_are_refused_where_they_would_be_ignored() -> None:
    r = run_cli(["run", "--device", "virtual", "--controller", "imrac-zn", "--gains",
                 "hip:K=1,Lambda=1;knee:K=1,Lambda=1", "--duration", "0.1"])  # fmt: skip
    assert r.returncode == 2 and "imrac-paper" in r.stderr and "Traceback" not in r.stderr
