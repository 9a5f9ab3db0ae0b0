"""Robustness campaigns: reproducible across executors, failures reported, resumable."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imrac.campaign import CampaignError, CampaignSpec, run_campaign, run_chunk
from imrac.campaign._core import perturbation_factors
from imrac.cli import main
from imrac.experiments import GaitExperiment, joint_controllers
from imrac.plants import PRESETS, ActuatorChain, JointModel, SensorChain
from imrac.sim import ZOHPlant, simulate_loop
from imrac.trajectories import gait_reference

SMALL = CampaignSpec(n_plants=12, chunk=4, duration_s=1.0, seed=7)


def test_chunk_statistics_equal_the_recorded_loop() -> None:
    # Independent of the stats kernel: the full record of simulate_loop on the same plants,
    # summarised by the record's own tracking metrics (noise off so the streams need not match).
    spec = CampaignSpec(n_plants=3, chunk=3, duration_s=2.0, seed=1, noise_std_rad=0.0,
                        controllers=("imrac-zn", "pd"))  # fmt: skip
    out = run_chunk(spec, 0)
    ref = gait_reference(duration_s=2.0).angles_rad
    ctrls = {c: joint_controllers(GaitExperiment(), c)[0] for c in spec.controllers}
    for ji, j in enumerate(("hip", "knee")):
        m = PRESETS[f"amiri2023:{j}"]
        f = np.column_stack([out[f"{j}_f_{n}"] for n in ("b", "a1", "a2", "a3", "a4")])
        plants = [JointModel(*(np.array([m.b, m.a1, m.a2, m.a3, m.a4]) * row)) for row in f]
        for c in spec.controllers:
            rec = simulate_loop(
                ZOHPlant(plants, 1e-3), ctrls[c][ji], ref[:, ji], batch=3,
                actuator=ActuatorChain(), sensor=SensorChain(counts_per_rev=8192, delay_samples=1),
            )  # fmt: skip
            tm = rec.tracking()
            np.testing.assert_allclose(out[f"{c}_{j}_rms"], tm.rms.ravel(), rtol=1e-12)
            np.testing.assert_allclose(out[f"{c}_{j}_me"], tm.me.ravel(), rtol=1e-12)


@pytest.mark.parametrize("dist", ["loguniform", "normal"])
def test_perturbation_factors_within_bounds(dist: str) -> None:
    spec = CampaignSpec(perturb=0.2, distribution=dist)
    f = perturbation_factors(spec, 20000, np.random.default_rng(0))
    assert f.min() >= 0.8 - 1e-12 and f.max() <= 1.2 + 1e-12
    logs = np.log(f)
    if dist == "loguniform":  # uniform in log: mean of log at the midpoint of the log range
        assert abs(logs.mean() - (np.log(0.8) + np.log(1.2)) / 2) < 0.002
    else:
        assert abs(np.median(f) - 1.0) < 0.005 and 0.08 < f.std() < 0.1


def test_same_seed_same_results_local_and_dask(tmp_path: Path) -> None:
    a = run_campaign(SMALL, executor="local", progress=None, workers=2)
    b = run_campaign(SMALL, executor="dask-local", progress=None)
    c = run_campaign(SMALL, executor="local", progress=None, workers=1)
    assert a.summary["n_plants"] == 12 and not a.failed
    for k in a.table:
        np.testing.assert_array_equal(a.table[k], b.table[k], err_msg=k)
        np.testing.assert_array_equal(a.table[k], c.table[k], err_msg=k)
    other = run_campaign(CampaignSpec(n_plants=12, chunk=4, duration_s=1.0, seed=8), progress=None)
    assert not np.array_equal(a.table["hip_f_b"], other.table["hip_f_b"])


def test_a_failing_chunk_is_reported_with_its_seed_and_the_rest_runs() -> None:
    spec = CampaignSpec(n_plants=12, chunk=4, duration_s=1.0, seed=7, fail_chunks=(1,))
    r = run_campaign(spec, progress=None)
    assert [f["chunk"] for f in r.failed] == [1]
    assert r.failed[0]["seed"] == 7 and r.failed[0]["spawn_key"] == [1]
    assert "fails on purpose" in r.failed[0]["error"]
    assert r.summary["n_plants"] == 8
    good = run_campaign(SMALL, progress=None)
    np.testing.assert_array_equal(r.table["plant"], np.r_[0:4, 8:12])
    np.testing.assert_array_equal(
        r.table["mrac_hip_rms"], good.table["mrac_hip_rms"][np.r_[0:4, 8:12]]
    )


def test_interrupted_campaign_resumes_where_it_stopped(tmp_path: Path) -> None:
    out = tmp_path / "c"
    seen: list[int] = []

    def interrupt(i: int) -> None:
        seen.append(i)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(SMALL, out=out, progress=None, workers=1, on_chunk=interrupt)
    finished = sorted(int(p.stem.split("-")[1]) for p in (out / "chunks").glob("chunk-*.parquet"))
    assert finished == sorted(seen)
    with pytest.raises(CampaignError, match="--resume"):
        run_campaign(SMALL, out=out, progress=None)
    ran: list[int] = []
    r = run_campaign(SMALL, out=out, resume=True, progress=None, on_chunk=ran.append)
    assert sorted(r.skipped) == finished and sorted(ran) == sorted(set(range(3)) - set(finished))
    fresh = run_campaign(SMALL, progress=None)
    for k in fresh.table:
        np.testing.assert_array_equal(r.table[k], fresh.table[k], err_msg=k)
    with pytest.raises(CampaignError, match="other settings"):
        run_campaign(CampaignSpec(n_plants=12, chunk=4, duration_s=1.0, seed=9), out=out,
                     resume=True, progress=None)  # fmt: skip


def test_cli_json_and_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "camp"
    rc = main(["campaign", "--n-plants", "8", "--chunk", "4", "--duration", "1", "--seed", "3",
               "--out", str(out), "--json", "--quiet"])  # fmt: skip
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_plants"] == 8
    for c in ("mrac", "imrac-zn", "imrac"):
        for j in ("hip", "knee"):
            s = d["summary"][c][j]
            assert {"rms_p50", "rms_p95", "diverged"} <= set(s)
            assert s["rms_p50"] <= s["rms_p95"]
    assert set(d["share_imrac_beats_mrac"]) == {"hip", "knee"}
    for f in ("results.parquet", "summary.json", "summary.md", "rms_hist.png", "rms_box.png"):
        assert (out / f).is_file(), f
    import pyarrow.parquet as pq

    assert pq.read_table(out / "results.parquet").num_rows == 8


@pytest.mark.parametrize(
    "argv",
    [
        ["--n-plants", "0"],
        ["--perturb", "1.5"],
        ["--perturb", "nan"],
        ["--executor", "bogus"],
        ["--chunk", "0"],
        ["--distribution", "gamma"],
        ["--controllers", "foo"],
        ["--resume"],
        ["--duration", "-1"],
        ["--plant", "nosuch"],
        ["--seed", "-1"],
    ],
)
def test_cli_bad_input(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("imrac: error:")


def test_dask_missing_is_a_clear_message(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(CampaignError, match="pip install 'imrac\\[dask\\]'"):
        run_campaign(SMALL, executor="dask-local", progress=None)
