"""Robustness campaigns: reproducible across executors, failures reported, resumable."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from imrac.campaign import CampaignError, CampaignSpec, run_campaign, run_chunk
from imrac.campaign._core import perturbation_factors
from imrac.cli import main
from imrac.control import PD, PerJoint
from imrac.experiments import GaitExperiment, joint_controllers
from imrac.plants import PRESETS, ActuatorChain, JointModel, LegModel, SensorChain, virtual_leg
from imrac.plants._physical import default_links
from imrac.sim import ZOHPlant, simulate_loop
from imrac.sim._stats import leg_tracking_stats, tracking_stats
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


@pytest.mark.parametrize("noise", [0.0, 2e-4])
def test_leg_statistics_equal_the_recorded_loop(noise: float) -> None:
    # The nonlinear leg through the stats kernel against the full record of simulate_loop on
    # the same (perturbed) legs.  One leg with noise: both draw hip then knee per period from
    # the same generator, so the streams agree; three legs without.
    legs = [LegModel(virtual_leg("amiri2023:hip", "amiri2023:knee"))]
    if noise == 0.0:
        thigh, shank = default_links()
        for f in (0.8, 1.2):
            p = virtual_leg("amiri2023:hip", "amiri2023:knee")
            legs.append(LegModel(replace(p, shank=replace(shank, mass_kg=f * shank.mass_kg),
                                         thigh=replace(thigh, com_m=thigh.com_m / f))))  # fmt: skip
    ref = gait_reference(duration_s=1.5).angles_rad
    parts = joint_controllers(GaitExperiment(), "imrac-zn")[0]
    sensor = SensorChain(counts_per_rev=8192, noise_std_rad=noise, delay_samples=2)
    got = leg_tracking_stats(legs, (parts[0], parts[1]), ref, dt=1e-3, actuator=ActuatorChain(),
                             sensor=sensor, rng=np.random.default_rng(5))  # fmt: skip
    for i, leg in enumerate(legs):
        rec = simulate_loop(
            leg.discretize(1e-3), PerJoint(parts), ref, actuator=ActuatorChain(), sensor=sensor,
            rng=np.random.default_rng(5),
        )  # fmt: skip
        tm = rec.tracking()
        for ji, j in enumerate(("hip", "knee")):
            assert not got[j]["diverged"][i]
            np.testing.assert_allclose(got[j]["rms"][i], tm.rms[0, ji], rtol=1e-10)
            np.testing.assert_allclose(got[j]["me"][i], tm.me[0, ji], rtol=1e-10)
            np.testing.assert_allclose(got[j]["ae"][i], tm.ae[0, ji], rtol=1e-10)
    assert len({float(got["knee"]["rms"][i]) for i in range(len(legs))}) == len(legs)


def test_physical_chunk_statistics_equal_the_recorded_loop() -> None:
    # target="physical": each leg rebuilt here by hand from the chunk's factor columns (not by
    # perturbed_legs), run through simulate_loop's full record on the nonlinear leg.
    spec = CampaignSpec(n_plants=2, chunk=2, duration_s=1.0, seed=4, noise_std_rad=0.0,
                        target="physical", controllers=("mrac", "imrac-zn"))  # fmt: skip
    out = run_chunk(spec, 0)
    factor_cols = sorted(k for k in out if k.startswith("f_"))
    # Every link and motor field that enters the dynamics: not the shank's length, not the
    # back-EMF constants (0 in the virtual leg).
    assert len(factor_cols) == 4 + 3 + 2 * 6
    f = np.column_stack([out[k] for k in factor_cols])
    assert 0.8 <= f.min() and f.max() <= 1.2 and np.ptp(f) > 0.1
    nominal = virtual_leg("amiri2023:hip", "amiri2023:knee")
    ref = gait_reference(duration_s=1.0).angles_rad
    sensor = SensorChain(counts_per_rev=8192, delay_samples=1)
    for i in range(2):
        parts = {}
        for part in ("thigh", "shank", "hip_motor", "knee_motor"):
            obj = getattr(nominal, part)
            scaled = {}
            for fld in obj.__dataclass_fields__:
                key = f"f_{part}_{fld}"
                if key not in out:
                    assert (part, fld) == ("shank", "length_m") or fld == "back_emf_v_s_per_rad"
                    assert part == "shank" or getattr(obj, fld) == 0.0
                    scaled[fld] = getattr(obj, fld)
                    continue
                scaled[fld] = getattr(obj, fld) * out[key][i]
            parts[part] = type(obj)(**scaled)
        leg = LegModel(type(nominal)(g=nominal.g, **parts))
        for c in spec.controllers:
            ctrls = joint_controllers(GaitExperiment(), c)[0]
            rec = simulate_loop(leg.discretize(1e-3), PerJoint(ctrls), ref,
                                actuator=ActuatorChain(), sensor=sensor)  # fmt: skip
            tm = rec.tracking()
            for ji, j in enumerate(("hip", "knee")):
                np.testing.assert_allclose(out[f"{c}_{j}_rms"][i], tm.rms[0, ji], rtol=1e-10)
                np.testing.assert_allclose(out[f"{c}_{j}_me"][i], tm.me[0, ji], rtol=1e-10)


def test_physical_campaign_same_on_local_and_dask() -> None:
    spec = CampaignSpec(n_plants=6, chunk=3, duration_s=0.5, seed=2, target="physical")
    a = run_campaign(spec, executor="local", progress=None, workers=2)
    b = run_campaign(spec, executor="dask-local", progress=None)
    assert not a.failed and a.summary["n_plants"] == 6
    assert a.table.keys() == b.table.keys()
    for k in a.table:
        np.testing.assert_array_equal(a.table[k], b.table[k], err_msg=k)


def test_a_diverging_leg_is_flagged_on_both_joints() -> None:
    # Hips driven towards 20 rad: the nominal leg passes the 10 rad divergence bound, and its
    # knee's statistics are NaN too (the leg is one plant); a leg whose hip motor is too weak
    # to lift the thigh over the top (14 N m at 12 V against ~36 N m of gravity) stays bounded.
    p = virtual_leg("amiri2023:hip", "amiri2023:knee")
    weak_motor = replace(
        p.hip_motor, torque_constant_nm_per_a=0.005 * p.hip_motor.torque_constant_nm_per_a
    )
    legs = [LegModel(p), LegModel(replace(p, hip_motor=weak_motor))]
    far = np.zeros((4000, 2))
    far[:, 0] = 20.0
    s = leg_tracking_stats(legs, (PD(50.0, 0.0), PD(1.0, 0.05)), far, dt=1e-3,
                           actuator=ActuatorChain(), sensor=SensorChain(),
                           rng=np.random.default_rng(0))  # fmt: skip
    assert list(s["hip"]["diverged"]) == [True, False]
    assert list(s["knee"]["diverged"]) == [True, False]
    assert np.isnan(s["hip"]["rms"][0]) and np.isnan(s["knee"]["me"][0])
    assert np.isfinite(s["knee"]["rms"][1]) and 10.0 < s["hip"]["me"][1] <= 20.0


def test_a_plants_noise_does_not_depend_on_the_plants_before_it() -> None:
    # Plant 1 (bounded) after a plant that diverges early, or after one that does not: the
    # same noise, so the same statistics (bit for bit) — linear joints and legs alike.
    sensor = SensorChain(counts_per_rev=8192, noise_std_rad=2e-4, delay_samples=1)
    far = np.full(3000, 20.0)
    m = PRESETS["amiri2023:hip"]
    weak = [JointModel(m.b * f, m.a1, m.a2, m.a3, m.a4) for f in (0.01, 0.02)]
    runs = []
    for first in (m, weak[1]):
        runs.append(tracking_stats(ZOHPlant([first, weak[0]], 1e-3), PD(50.0, 0.0), far,
                                   actuator=ActuatorChain(), sensor=sensor,
                                   rng=np.random.default_rng(3)))  # fmt: skip
    assert list(runs[0]["diverged"]) == [True, False] and not runs[1]["diverged"].any()
    for k in ("me", "ae", "rms"):
        assert runs[0][k][1] == runs[1][k][1], k
    p = virtual_leg("amiri2023:hip", "amiri2023:knee")

    def weak_leg(f: float) -> LegModel:
        tc = f * p.hip_motor.torque_constant_nm_per_a
        return LegModel(replace(p, hip_motor=replace(p.hip_motor, torque_constant_nm_per_a=tc)))

    ref = np.zeros((3000, 2))
    ref[:, 0] = 20.0
    legs = []
    for first in (LegModel(p), weak_leg(0.004)):
        legs.append(leg_tracking_stats([first, weak_leg(0.005)], (PD(50.0, 0.0), PD(1.0, 0.05)),
                                       ref, dt=1e-3, actuator=ActuatorChain(), sensor=sensor,
                                       rng=np.random.default_rng(3)))  # fmt: skip
    assert legs[0]["hip"]["diverged"][0] and not legs[1]["hip"]["diverged"].any()
    for j in ("hip", "knee"):
        assert legs[0][j]["rms"][1] == legs[1][j]["rms"][1], j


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


def test_an_external_dask_scheduler_gives_the_same_results(tmp_path: Path) -> None:
    # A scheduler and two single-thread workers in their own processes, as on a cluster, reached
    # by `dask://HOST:PORT` only.
    dask_cli = str(Path(sys.executable).with_name("dask"))
    info = tmp_path / "scheduler.json"
    procs = [subprocess.Popen(
        [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(info)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )]  # fmt: skip
    try:
        t0 = time.monotonic()
        while not info.is_file() or not info.read_text().strip():
            assert time.monotonic() - t0 < 60, "the scheduler did not start"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs += [subprocess.Popen(
            [dask_cli, "worker", "--scheduler-file", str(info), "--nthreads", "1",
             "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        ) for _ in range(2)]  # fmt: skip
        remote = run_campaign(SMALL, executor="dask://" + address.removeprefix("tcp://"),
                              progress=None)  # fmt: skip
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=30)
    local = run_campaign(SMALL, executor="local", progress=None, workers=1)
    assert not remote.failed and remote.summary["n_plants"] == 12
    for k in local.table:
        np.testing.assert_array_equal(local.table[k], remote.table[k], err_msg=k)


def test_an_unreachable_scheduler_is_one_clear_line(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["campaign", "--quiet", "--n-plants", "2", "--duration", "0.1",
                 "--executor", f"dask://127.0.0.1:{port}"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach the Dask scheduler" in err[0]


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

    tab = pq.read_table(out / "results.parquet").to_pydict()
    assert len(tab["plant"]) == 8
    # The summary recomputed here from the per-plant table, plant by plant.
    for j in ("hip", "knee"):
        mrac = [r for r, dv in zip(tab[f"mrac_{j}_rms"], tab[f"mrac_{j}_diverged"], strict=True)
                if not dv]  # fmt: skip
        s = d["summary"]["mrac"][j]
        assert s["rms_p50"] == pytest.approx(float(np.median(mrac)), rel=1e-12)
        assert s["diverged"] == pytest.approx(sum(tab[f"mrac_{j}_diverged"]) / 8)
        wins = 0
        for k in range(8):
            ri, rm = tab[f"imrac_{j}_rms"][k], tab[f"mrac_{j}_rms"][k]
            if not tab[f"imrac_{j}_diverged"][k] and (tab[f"mrac_{j}_diverged"][k] or ri < rm):
                wins += 1
        assert d["share_imrac_beats_mrac"][j] == pytest.approx(wins / 8)


def test_cli_physical_target(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "phys"
    rc = main(["campaign", "--n-plants", "3", "--chunk", "3", "--duration", "0.5",
               "--perturb-target", "physical", "--out", str(out), "--quiet"])  # fmt: skip
    assert rc == 0
    assert "nonlinear leg" in capsys.readouterr().out
    import pyarrow.parquet as pq

    cols = pq.read_table(out / "results.parquet").column_names
    assert "f_hip_motor_resistance_ohm" in cols and "hip_f_b" not in cols
    assert json.loads((out / "summary.json").read_text())["settings"]["target"] == "physical"


@pytest.mark.parametrize(
    "argv",
    [
        ["--n-plants", "0"],
        ["--perturb", "1.5"],
        ["--perturb", "nan"],
        ["--executor", "bogus"],
        ["--chunk", "0"],
        ["--distribution", "gamma"],
        ["--perturb-target", "masses"],
        ["--controllers", "foo"],
        ["--resume"],
        ["--duration", "-1"],
        ["--plant", "nosuch"],
        ["--seed", "-1"],
        ["--n-plants", "many"],
        ["--noise-std-rad", "-1"],
        ["--delay-samples", "-1"],
    ],
)
def test_cli_bad_input(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["campaign", "--quiet", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("imrac: error:")


def test_cli_progress_bar_goes_to_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["campaign", "--n-plants", "6", "--chunk", "2", "--duration", "0.2", "--json"])
    assert rc == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["n_plants"] == 6  # stdout stays pure JSON
    frames = cap.err.split("\r")
    assert [f.split("] ")[1].split(" chunks")[0] for f in frames if f] == [
        "0/3", "1/3", "2/3", "3/3"
    ]  # fmt: skip
    assert cap.err.endswith("\n") and "[" + "#" * 30 + "]" in frames[-1]


def test_cli_bad_out_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "results.txt"
    a_file.write_text("keep")
    small = ["campaign", "--quiet", "--n-plants", "2", "--duration", "0.1"]
    for out, what in ((a_file, "not a directory"), (tmp_path / "no" / "such", "does not exist")):
        assert main([*small, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0]
    assert a_file.read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == [
        "results.txt"
    ]
    # A directory that holds another campaign is refused unless --resume (and then only with the
    # same settings), and keeps what it had.
    out = tmp_path / "camp"
    assert main([*small, "--out", str(out)]) == 0
    capsys.readouterr()
    before = sorted(p.name for p in out.rglob("*"))
    assert main([*small, "--out", str(out)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main([*small, "--seed", "5", "--out", str(out), "--resume"]) == 2
    assert "seed" in capsys.readouterr().err
    assert sorted(p.name for p in out.rglob("*")) == before


def test_dask_missing_is_a_clear_message(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(CampaignError, match="pip install 'imrac\\[dask\\]'"):
        run_campaign(SMALL, executor="dask-local", progress=None)
