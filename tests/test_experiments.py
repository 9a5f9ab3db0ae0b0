"""Walking experiments: Table 6 statistics, reproducibility, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from imrac.adaptive import MITPD2023, reference_model_2023
from imrac.control import PerJoint
from imrac.experiments import ExperimentError, GaitExperiment, run_gait_experiment
from imrac.plants import PRESETS, ActuatorChain
from imrac.sim import LinearJoints, simulate_loop
from imrac.trajectories import gait_reference


@pytest.fixture(scope="module")
def linear_run() -> object:
    return run_gait_experiment(
        GaitExperiment(truth="linear", duration_s=6.0, controllers=("mrac", "imrac-zn", "pd"))
    )


def test_stats_are_the_table_6_statistics_of_the_tracking_error(linear_run: object) -> None:
    r = linear_run
    ref = gait_reference(duration_s=6.0)
    for name, rec in r.records.items():  # type: ignore[attr-defined]
        e = ref.angles_rad - rec.angle[:, 0, :]
        for i, j in enumerate(("hip", "knee")):
            s = r.stats[name][j]  # type: ignore[attr-defined]
            assert s["me"] == pytest.approx(np.max(np.abs(e[:, i])), rel=1e-12)
            assert s["ae"] == pytest.approx(np.mean(np.abs(e[:, i])), rel=1e-12)
            assert s["rms"] == pytest.approx(np.sqrt(np.mean(e[:, i] ** 2)), rel=1e-12)
    d = r.to_dict()  # type: ignore[attr-defined]
    assert set(d["results"]) == {"mrac", "imrac-zn", "pd"}
    assert set(d["results"]["mrac"]["hip"]) >= {"me", "ae", "rms"}
    assert "max_abs_voltage_v" in d and d["diverged"] == []


def test_experiment_imrac_paper_equals_a_hand_built_loop() -> None:
    # The experiment wires the 2023 law exactly as documented: H0 G model, printed gains.
    r = run_gait_experiment(
        GaitExperiment(truth="linear", duration_s=3.0, controllers=("imrac-paper",))
    )
    ref = gait_reference(duration_s=3.0)
    hip, knee = PRESETS["amiri2023:hip"], PRESETS["amiri2023:knee"]
    ctrl = PerJoint(
        [
            MITPD2023(reference_model_2023(hip), np.array([5.3422, 19.9215]), np.array([1.0, 1.0])),
            MITPD2023(reference_model_2023(knee), np.array([2.7663, 8.9214]), np.array([1.0, 1.0])),
        ]
    )
    rec = simulate_loop(
        LinearJoints([hip, knee], 1e-3), ctrl, ref.angles_rad, actuator=ActuatorChain(pwm_bits=None)
    )
    np.testing.assert_array_equal(rec.angle, r.records["imrac-paper"].angle)


def test_nonlinear_truth_same_seed_same_result_and_frozen_analysis() -> None:
    cfg = GaitExperiment(duration_s=1.5, controllers=("imrac-zn",), seed=4)
    a, b = run_gait_experiment(cfg), run_gait_experiment(cfg)
    np.testing.assert_array_equal(a.records["imrac-zn"].angle, b.records["imrac-zn"].angle)
    c = run_gait_experiment(GaitExperiment(duration_s=1.5, controllers=("imrac-zn",), seed=5))
    assert not np.array_equal(a.records["imrac-zn"].angle, c.records["imrac-zn"].angle)
    fa = a.frozen["imrac-zn"]["hip"]
    assert fa.time.size == 2 and fa.stable.dtype == bool


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"controllers": ("lqr",)}, "unknown controller"),
        ({"family": "amiri2020"}, "unknown plant family"),
        ({"rates": {"hip": (-1.0, 0.0), "knee": (1.0, 1.0)}}, ">= 0"),
        ({"duration_s": 0.0}, "positive"),
        ({"controllers": ("pd", "pd")}, "twice"),
    ],
)
def test_bad_settings(kw: dict[str, object], msg: str) -> None:
    with pytest.raises(ExperimentError, match=msg):
        GaitExperiment(**kw)  # type: ignore[arg-type]
