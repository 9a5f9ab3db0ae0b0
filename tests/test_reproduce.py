"""``imrac reproduce``: files, table structure, and the key numbers checked independently.

Reference values are the papers' printed numbers (typed here from the cited tables) and
closed-form or python-control computations done in this file; nothing is copied from the
output of the code under test.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.signal import cont2discrete

import imrac.reproduce as reproduce_module
from imrac.cli import main
from imrac.reproduce import (
    AGREES,
    CANNOT,
    DIFFERS,
    HOLDS,
    NOT_HOLD,
    ReproduceError,
    reproduce,
)
from imrac.trajectories import gait_reference

# 2019 Table 1: b, a1, a2, a3, a4.
PLANTS_2019 = {
    "hip": (52.1017, 0.001, 0.4396, 3.1604, 8.9409),
    "knee": (52.1017, 0.001, 0.1321, 1.1838, 3.4727),
}
# 2019 Table 2: Kp, Ki, Kd.
TABLE2_2019 = {"hip": (5.2522, 9.9557, 0.3898), "knee": (2.1933, 3.9952, 0.1823)}
# 2023 Table 2: b, a1, a2, a3, a4.
PLANTS_2023 = {
    "hip": (26.4499, 0.001, 0.2362, 1.606, 4.6603),
    "knee": (25.9909, 0.001, 0.0641, 0.5658, 1.7326),
}
# 2023 Table 3 (GA) and Table 4 (PSO): K, Lambda.
PRINTED_2023 = {
    ("hip", "GA"): (1.6017, 2.1741),
    ("knee", "GA"): (2.7663, 8.9214),
    ("hip", "PSO"): (5.3422, 19.9215),
    ("knee", "PSO"): (6.9391, 22.4260),
}
# 2023 §3.2-3.3: final objective values reported below Figs 2 and 4.
FINAL_OBJ_2023 = {
    ("hip", "GA"): 9.7e-6,
    ("knee", "GA"): 1.1e-4,
    ("hip", "PSO"): 8.7e-8,
    ("knee", "PSO"): 1.5e-5,
}
# 2023 Table 5: (AE, rise time).
TABLE5_2023 = {
    ("hip", "GA"): (0.0511, 1.2411),
    ("hip", "PSO"): (0.0485, 1.1967),
    ("hip", "Z-N"): (0.0585, 1.3406),
    ("knee", "GA"): (0.0302, 1.1366),
    ("knee", "PSO"): (0.03211, 1.1500),
    ("knee", "Z-N"): (0.04448, 1.1954),
}
# 2023 Table 6 and 2019 Table 3: (ME, AE, RMS) per controller and joint.
TABLE6_2023 = {
    ("MRAC", "hip"): (0.2, 0.079, 0.0929),
    ("MRAC", "knee"): (0.3450, 0.0823, 0.1074),
    ("IMRAC-ZN", "hip"): (0.1611, 0.0375, 0.0593),
    ("IMRAC-ZN", "knee"): (0.3118, 0.0724, 0.1100),
    ("IMRAC", "hip"): (0.0488, 0.0079, 0.01318),
    ("IMRAC", "knee"): (0.1096, 0.0199, 0.0328),
}
TABLE3_2019 = {
    ("MRAC", "hip"): (0.2, 0.079, 0.0929),
    ("MRAC", "knee"): (0.3450, 0.0823, 0.1074),
    ("IMRAC", "hip"): (0.0488, 0.0079, 0.0131),
    ("IMRAC", "knee"): (0.1096, 0.0199, 0.0238),
}
NAMES = {
    "MRAC": "mrac",
    "IMRAC-ZN": "imrac-zn",
    "IMRAC": "imrac",
    "IMRAC, designed by imrac": "imrac-designed",
}
DESIGNED = "IMRAC, designed by imrac"
WALK_TABLES = {
    "2023_table6_nonlinear": ("2023_nonlinear", TABLE6_2023),
    "2023_table6_linear": ("2023_linear", TABLE6_2023),
    "2019_table3": ("2019_nonlinear", TABLE3_2019),
}
TABLES = {
    "2019_table2_gains",
    "2019_table2_ultimate_point",
    "2019_table2_consistency",
    "2023_table3_ga",
    "2023_table4_pso",
    "2023_final_objective",
    "2023_convergence",
    "2023_table5",
    "2023_actuator_aware",
    *WALK_TABLES,
    "claims",
    "experiment_diagnostics",
}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# The tests walk 10 s instead of the CLI's 78 s (three 78 s experiments take about a minute);
# every check below recomputes from what the run returns, so none depends on the length.
TEST_WALK_S = 10.0
SINE_2019 = {"amp": (0.3, 0.3), "offset": (0.0, 0.3), "period": 2.5}


@pytest.fixture(scope="module")
def repro(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    out = tmp_path_factory.mktemp("repro") / "out"
    result = reproduce(
        "all", out, seed=0, experiment_duration_s=TEST_WALK_S, return_experiments=True
    )
    tables = json.loads((out / "tables.json").read_text(encoding="utf-8"))
    return out, result, tables


def rows(tables: dict[str, Any], key: str, **match: Any) -> list[dict[str, Any]]:
    return [
        r for r in tables["tables"][key]["rows"] if all(r.get(k) == v for k, v in match.items())
    ]


def one(tables: dict[str, Any], key: str, **match: Any) -> dict[str, Any]:
    found = rows(tables, key, **match)
    assert len(found) == 1, (key, match, found)
    return found[0]


def closed_loop_pd(joint: str, k: float, lam: float) -> Any:
    b, *a = PLANTS_2023[joint]
    g = ct.tf([b], a)
    c = ct.tf([k * lam, k], [1.0])
    return ct.feedback(c * g, 1)


# --- files --------------------------------------------------------------------------------
def test_files_written_and_pngs_are_pngs(
    repro: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    out, result, tables = repro
    assert (out / "report.md").is_file() and (out / "tables.json").is_file()
    names = [f["file"] for f in tables["figures"]]
    assert len(names) >= 4
    for name in names:
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert len(data) > 5000
    assert {Path(f).name for f in result["files"]} == {*names, "report.md", "tables.json"}
    assert not [p for p in out.iterdir() if p.name.startswith(".tmp-")]


def test_report_has_sections_tables_and_figure_links(
    repro: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    out, _, tables = repro
    text = (out / "report.md").read_text(encoding="utf-8")
    assert text.startswith("# Paper reproduction")
    assert "seed 0" in text and "imrac 0.1.0" in text
    assert "## Where the paper's numbers cannot follow" in text
    for t in tables["tables"].values():
        assert t["title"] in text
    for f in tables["figures"]:
        assert f"]({f['file']})" in text
    # Markdown tables are well formed: every row of a table has the header's cell count.
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("|---"):
            width = lines[i - 1].count(" | ")
            j = i + 1
            while j < len(lines) and lines[j].startswith("| "):
                assert lines[j].replace("\\|", "").count(" | ") == width, lines[j]
                j += 1


def test_tables_json_structure(repro: tuple[Path, dict[str, Any], dict[str, Any]]) -> None:
    _, result, tables = repro
    assert set(tables["tables"]) == TABLES
    assert tables["meta"]["seed"] == 0 and tables["meta"]["paper"] == "all"
    allowed = set(tables["meta"]["verdicts"])
    for key, t in tables["tables"].items():
        assert t["rows"], key
        for r in t["rows"]:
            assert {"paper", "ours", "rel_diff", "verdict"} <= set(r), (key, r)
            assert r["verdict"] in allowed
            if r["paper"] is not None and r["ours"] is not None and r["paper"] != 0:
                assert r["rel_diff"] == pytest.approx(
                    (r["ours"] - r["paper"]) / abs(r["paper"]), rel=1e-12
                )
            if r["verdict"] == AGREES:
                assert abs(r["rel_diff"]) <= t["tolerance_rel"]
            if r["verdict"] in (DIFFERS, CANNOT) and t["tolerance_rel"] is not None:
                assert r["rel_diff"] is None or abs(r["rel_diff"]) > t["tolerance_rel"]
    # The returned dict is the file's content plus the file list (and the experiments).
    assert result["tables"] == tables["tables"]
    assert set(result) - set(tables) == {"files", "experiments"}
    json.dumps(tables, allow_nan=False)


# --- 2019 Table 2 ---------------------------------------------------------------------------
@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_table2_inconsistent_with_eqs_30_32(
    repro: tuple[Path, dict[str, Any], dict[str, Any]], joint: str
) -> None:
    _, _, tables = repro
    kp, ki, kd = TABLE2_2019[joint]
    # By hand: eq 30 -> Kcr, eq 31 -> Tu, eq 32 -> Kd.
    kcr = kp / 0.6
    tu = 1.2 * kcr / ki
    kd_pred = 3.0 * kcr * tu / 40.0
    row = one(tables, "2019_table2_consistency", joint=joint, equations="eqs 30+31")
    assert row["kcr"] == pytest.approx(kcr, rel=1e-12)
    assert row["tu_s"] == pytest.approx(tu, rel=1e-12)
    assert row["paper"] == kd and row["ours"] == pytest.approx(kd_pred, rel=1e-12)
    # Any Z-N triple has Ki Kd / Kp^2 = (1.2 * 0.075) / 0.6^2 = 1/4; Table 2 does not.
    invariant = ki * kd / kp**2
    assert row["invariant"] == pytest.approx(invariant, rel=1e-12)
    assert abs(invariant - 0.25) > 0.05
    assert abs(kd_pred / kd - 1.0) > 0.3  # printed Kd is 40-45 % below eq 32's
    for r in rows(tables, "2019_table2_consistency", joint=joint):
        assert r["verdict"] == CANNOT
    # Kcr and Tu the printed gains imply, reported against the plant's.
    ult_k = one(tables, "2019_table2_ultimate_point", joint=joint, quantity="Kcr (V/rad)")
    ult_t = one(tables, "2019_table2_ultimate_point", joint=joint, quantity="Tu (s)")
    assert ult_k["paper"] == pytest.approx(kcr, rel=1e-12)
    assert ult_t["paper"] == pytest.approx(tu, rel=1e-12)


@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_ultimate_point_closed_form(
    repro: tuple[Path, dict[str, Any], dict[str, Any]], joint: str
) -> None:
    _, _, tables = repro
    b, a1, a2, a3, a4 = PLANTS_2019[joint]
    w2 = a3 / a1  # ω_u² = a3/a1
    ku = (a2 * a3 / a1 - a4) / b  # Ku = (a2 a3/a1 − a4)/b
    tu = 2.0 * math.pi / math.sqrt(w2)
    ult_k = one(tables, "2019_table2_ultimate_point", joint=joint, quantity="Kcr (V/rad)")
    ult_t = one(tables, "2019_table2_ultimate_point", joint=joint, quantity="Tu (s)")
    assert ult_k["ours"] == pytest.approx(ku, rel=1e-9)
    assert ult_t["ours"] == pytest.approx(tu, rel=1e-9)
    # Algorithm 1 lands within one search step (Ks = 0.01) and measures Tu within 0.5 %.
    assert abs(ult_k["ours_search"] - ku) <= 0.01 + 1e-12
    assert ult_t["ours_search"] == pytest.approx(tu, rel=5e-3)
    # Z-N gains from the analytic point (eqs 30-32 applied here).
    expect = {"Kp": 0.6 * ku, "Ki": 1.2 * ku / tu, "Kd": 3.0 * ku * tu / 40.0}
    for g, v in expect.items():
        r = one(tables, "2019_table2_gains", joint=joint, gain=g, ours_from="analytic Ku, Tu")
        assert r["ours"] == pytest.approx(v, rel=1e-9)
        assert r["paper"] == TABLE2_2019[joint][("Kp", "Ki", "Kd").index(g)]
        assert r["verdict"] == DIFFERS


# --- 2023 objective, Tables 3-5 ------------------------------------------------------------
@pytest.mark.parametrize("key", list(PRINTED_2023))
def test_itae_of_printed_gains_vs_python_control(
    repro: tuple[Path, dict[str, Any], dict[str, Any]], key: tuple[str, str]
) -> None:
    _, _, tables = repro
    joint, method = key
    k, lam = PRINTED_2023[key]
    t = np.linspace(0.0, 10.0, 10001)
    y = ct.step_response(closed_loop_pd(joint, k, lam), t).outputs
    itae = trapezoid(t * np.abs(1.0 - y), t)
    row = one(tables, "2023_final_objective", joint=joint, method=method)
    assert row["paper"] == FINAL_OBJ_2023[key]
    assert row["ours"] == pytest.approx(itae, rel=1e-6)
    b, _, _, _, a4 = PLANTS_2023[joint]
    e_ss = a4 / (a4 + k * b)
    assert row["e_ss"] == pytest.approx(e_ss, rel=1e-12)
    # The steady-state error alone: e_ss T²/2 over 10 s; ITAE stays above it minus the
    # transient's own ITAE about the final value.
    assert row["steady_part"] == pytest.approx(50.0 * e_ss, rel=1e-9)
    y_ss = k * b / (a4 + k * b)
    transient = trapezoid(t * np.abs(y - y_ss), t)
    assert row["transient_part"] == pytest.approx(transient, rel=1e-5)
    assert itae >= 50.0 * e_ss - transient - 1e-9
    # K whose steady-state error alone would give the printed value.
    f = FINAL_OBJ_2023[key]
    assert row["k_needed"] == pytest.approx(a4 * (50.0 / f - 1.0) / b, rel=1e-9)
    assert row["k_needed"] > 1e4 * k
    assert row["verdict"] == CANNOT
    assert itae > 1e3 * f


@pytest.mark.parametrize("key", list(PRINTED_2023))
def test_table5_printed_gains_vs_python_control(
    repro: tuple[Path, dict[str, Any], dict[str, Any]], key: tuple[str, str]
) -> None:
    _, _, tables = repro
    joint, method = key
    k, lam = PRINTED_2023[key]
    loop = closed_loop_pd(joint, k, lam)
    t = np.linspace(0.0, 10.0, 10001)
    y = ct.step_response(loop, t).outputs
    ae = one(tables, "2023_table5", joint=joint, method=method, metric="AE (rad)")
    assert ae["paper"] == TABLE5_2023[key][0]
    assert ae["ours"] == pytest.approx(np.mean(np.abs(1.0 - y)), rel=1e-6)
    rise = one(tables, "2023_table5", joint=joint, method=method, metric="rise time (s)")
    assert rise["paper"] == TABLE5_2023[key][1]
    # python-control's rise time takes the first sample past each limit: on a 1 µs grid
    # that quantisation is < 0.2 % of these millisecond rises.
    tf = np.linspace(0.0, 0.01, 10001)
    info = ct.step_info(ct.step_response(loop, tf).outputs, tf, yfinal=ct.dcgain(loop))
    assert rise["ours"] == pytest.approx(info["RiseTime"], rel=5e-3, abs=2e-6)
    assert rise["ours"] < 0.01 < rise["paper"]
    assert rise["verdict"] == CANNOT


def test_table5_zn_uses_pd_map(repro: tuple[Path, dict[str, Any], dict[str, Any]]) -> None:
    _, _, tables = repro
    for joint in ("hip", "knee"):
        for metric in ("AE (rad)", "rise time (s)"):
            r = one(tables, "2023_table5", joint=joint, method="Z-N", metric=metric)
            assert "Z-N PD map" in r["ours_gains"]
            assert r["paper"] == TABLE5_2023[(joint, "Z-N")][0 if metric.startswith("AE") else 1]


@pytest.mark.parametrize("num, method", [(3, "ga"), (4, "pso")])
def test_tables_3_4_printed_and_ours(
    repro: tuple[Path, dict[str, Any], dict[str, Any]], num: int, method: str
) -> None:
    _, _, tables = repro
    key = f"2023_table{num}_{method}"
    for joint in ("hip", "knee"):
        printed = PRINTED_2023[(joint, method.upper())]
        for g, v in zip(("K", "Lambda"), printed, strict=True):
            r = one(tables, key, joint=joint, gain=g)
            assert r["paper"] == v
            # Unsaturated ITAE has no interior optimum: our optimiser ends on the box.
            assert r["at_bound"], r
        obj = one(tables, key, joint=joint, gain="ITAE (10 s)")
        # Our optimum scores far below the printed gains on the same objective.
        assert obj["ours"] < obj["printed_gains_itae"]


def test_no_interior_optimum_and_saturated_variant(
    repro: tuple[Path, dict[str, Any], dict[str, Any]],
) -> None:
    _, _, tables = repro
    for joint in ("hip", "knee"):
        probe = tables["computations"]["2023_boundary"][joint]["unsaturated"]
        vals = [p["itae"] for p in probe]
        assert all(a > b for a, b in itertools.pairwise(vals))
        (sat,) = (
            r
            for r in rows(tables, "2023_actuator_aware", joint=joint)
            if "±12 V" in r["gains_from"]
        )
        assert sat["sampled_stable"] is True
        assert 0.0 < sat["ours"] < 5.0
    assert tables["histories"]["2023_hip_pso_saturated"]


def test_sampled_stability_independent(repro: tuple[Path, dict[str, Any], dict[str, Any]]) -> None:
    """max |z| of the 1 kHz loop from scipy's ZOH plant and the discrete PD by hand."""
    _, _, tables = repro
    dt, tf = 1e-3, 2e-3  # control period; derivative filter of the discrete PD
    for r in tables["tables"]["2023_actuator_aware"]["rows"]:
        b, *a = PLANTS_2023[r["joint"]]
        nz, dz, _ = cont2discrete(([b], a), dt, method="zoh")
        nz = np.trim_zeros(np.ravel(nz), "f")
        k, lam = r["K"], r["Lambda"]
        # C(z) = K + K Λ (z − 1)/((Tf + dt) z − Tf): backward difference with first-order filter.
        den_c = np.array([tf + dt, -tf])
        num_c = np.polyadd(k * den_c, k * lam * np.array([1.0, -1.0]))
        char = np.polyadd(np.polymul(den_c, np.ravel(dz)), np.polymul(num_c, nz))
        radius = float(np.max(np.abs(np.roots(char))))
        assert r["sampled_max_abs_z"] == pytest.approx(radius, rel=1e-8)
    printed_pso_hip = one(
        tables, "2023_actuator_aware", joint="hip", gains_from="printed PSO (Table 4)"
    )
    assert printed_pso_hip["sampled_stable"] is False


# --- CLI ------------------------------------------------------------------------------------
def test_cli_unknown_paper(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["reproduce", "--paper", "2020", "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "2020" in err
    assert not (tmp_path / "o").exists()


def test_cli_out_is_existing_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "taken"
    f.write_text("x")
    code = main(["reproduce", "--paper", "2019", "--out", str(f)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "not a directory" in err
    assert f.read_text() == "x"


def test_cli_bad_seed(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for seed in ("-1", "x"):
        code = main(["reproduce", "--paper", "2019", "--out", str(tmp_path), "--seed", seed])
        _, err = capsys.readouterr()
        assert code == 2 and len(err.strip().splitlines()) == 1


def test_library_refuses_before_work(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ReproduceError, match="not a directory"):
        reproduce("all", f)
    with pytest.raises(ReproduceError, match="unknown paper"):
        reproduce("1999", tmp_path)
    with pytest.raises(ReproduceError, match="seed"):
        reproduce("2019", tmp_path, seed=-3)
    for bad in (0.0, -1.0, math.nan, math.inf, True, "10"):
        with pytest.raises(ReproduceError, match="experiment duration"):
            reproduce("2019", tmp_path / "never", experiment_duration_s=bad)  # type: ignore[arg-type]
    assert not (tmp_path / "never").exists()


def test_cli_2019_json(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(reproduce_module, "EXPERIMENT_DURATION_S", 3.0)  # a short walk
    out_dir = tmp_path / "r2019"
    code = main(["reproduce", "--paper", "2019", "--out", str(out_dir), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    data = json.loads(out)
    assert data["meta"]["experiment_duration_s"] == 3.0
    assert set(data["tables"]) == {k for k in TABLES if k.startswith("2019")} | {
        "claims",
        "experiment_diagnostics",
    }
    # Only the 2019 claims and the observations on the printed tables.
    assert {r["paper_of"] for r in data["tables"]["claims"]["rows"]} == {"2019", "both"}
    assert json.loads((out_dir / "tables.json").read_text())["tables"] == data["tables"]
    assert (out_dir / "report.md").is_file()


# --- walking experiments: 2023 Table 6, 2019 Table 3, claims --------------------------------
Repro = tuple[Path, dict[str, Any], dict[str, Any]]
SOURCES = {
    "ours, virtual exoskeleton": "nonlinear",
    "ours, identified models alone": "linear",
}


def by_hand(error: np.ndarray) -> tuple[float, float, float]:
    """ME = max|e|, AE = mean|e|, RMS = sqrt(mean e²), written out."""
    n = error.size
    me = max(abs(float(x)) for x in error)
    ae = sum(abs(float(x)) for x in error) / n
    rms = math.sqrt(sum(float(x) ** 2 for x in error) / n)
    return me, ae, rms


def quintic(t: np.ndarray, ramp: float) -> np.ndarray:
    x = np.clip(t / ramp, 0.0, 1.0)
    return 10 * x**3 - 15 * x**4 + 6 * x**5


@pytest.mark.parametrize("key", list(WALK_TABLES))
def test_walking_tables_printed_values(repro: Repro, key: str) -> None:
    _, _, tables = repro
    exp_key, printed = WALK_TABLES[key]
    t = tables["tables"][key]
    assert t["tolerance_rel"] == 0.25
    # The printed rows, and beside them the IMRAC designed by imrac (not in the paper).
    assert len(t["rows"]) == 3 * len(printed) + 3 * 2
    for joint in ("hip", "knee"):
        for metric in ("ME", "AE", "RMS"):
            row = one(tables, key, controller=DESIGNED, joint=joint, metric=metric)
            assert row["paper"] is None and row["verdict"] == "not in the paper"
    for (ctrl, joint), values in printed.items():
        for metric, v in zip(("ME", "AE", "RMS"), values, strict=True):
            row = one(tables, key, controller=ctrl, joint=joint, metric=metric)
            assert row["paper"] == v
            if row["verdict"] == DIFFERS:
                assert row["reason"]
    assert tables["meta"]["experiment_duration_s"] == TEST_WALK_S
    assert tables["meta"]["experiment_wall_time_s"][exp_key] > 0


@pytest.mark.parametrize("key", list(WALK_TABLES))
def test_walking_stats_recomputed_from_records(repro: Repro, key: str) -> None:
    """ME, AE, RMS by hand on reference − true angle of the returned records."""
    _, result, tables = repro
    exp_key, printed = WALK_TABLES[key]
    exp = result["experiments"][exp_key]
    n = round(TEST_WALK_S / 1e-3)
    for ctrl, joint in [*printed, (DESIGNED, "hip"), (DESIGNED, "knee")]:
        rec = exp.records[NAMES[ctrl]]
        i = ("hip", "knee").index(joint)
        assert rec.angle.shape == (n, 1, 2)
        e = rec.reference[:, 0, i] - rec.angle[:, 0, i]
        finite = bool(np.all(np.isfinite(rec.angle[:, 0, i]))) and bool(
            np.max(np.abs(rec.angle[:, 0, i])) <= 10.0
        )
        expect = by_hand(e) if finite else (None, None, None)
        for metric, v in zip(("ME", "AE", "RMS"), expect, strict=True):
            row = one(tables, key, controller=ctrl, joint=joint, metric=metric)
            if v is None:
                assert row["ours"] is None and row["verdict"] == DIFFERS
            else:
                assert row["ours"] == pytest.approx(v, rel=1e-9)
        sat = float(np.mean(np.abs(rec.voltage[:, 0, i]) >= 0.999 * 12.0))
        assert row["saturated_share"] == pytest.approx(sat, abs=1e-15)
    # The linear table's "other truth" column is the nonlinear table's "ours" and back.
    if key.startswith("2023"):
        other = "2023_table6_linear" if key.endswith("nonlinear") else "2023_table6_nonlinear"
        for r in tables["tables"][key]["rows"]:
            o = one(tables, other, controller=r["controller"], joint=r["joint"], metric=r["metric"])
            assert r["ours_other_truth"] == o["ours"]


def test_walking_references_are_the_stated_ones(repro: Repro) -> None:
    _, result, _ = repro
    t = np.arange(round(TEST_WALK_S / 1e-3)) * 1e-3
    # 2023: normal walking, 2.5 s stride, full amplitude (the experiment's defaults).
    gait = gait_reference(stride_s=2.5, amplitude=1.0, duration_s=TEST_WALK_S, dt=1e-3)
    for key in ("2023_nonlinear", "2023_linear"):
        for rec in result["experiments"][key].records.values():
            np.testing.assert_array_equal(rec.reference[:, 0, :], gait.angles_rad)
    # 2019: the documented sinusoid, written out: r(t) (offset + A sin(2π t / T)).
    w = 2 * math.pi / SINE_2019["period"]
    ramp = quintic(t, SINE_2019["period"])
    for rec in result["experiments"]["2019_nonlinear"].records.values():
        for i in range(2):
            q = ramp * (SINE_2019["offset"][i] + SINE_2019["amp"][i] * np.sin(w * t))
            np.testing.assert_allclose(rec.reference[:, 0, i], q, atol=1e-12)


def _stats_from_tables(tables: dict[str, Any], paper: str, on: str) -> dict[str, Any]:
    """{controller name: {joint: {me, ae, rms}}} for one evaluation of a claim."""
    printed = TABLE6_2023 if paper == "2023" else TABLE3_2019
    if on.startswith("printed"):
        table: dict[str, Any] = {}
        for (c, j), v in printed.items():
            table.setdefault(NAMES[c], {})[j] = dict(zip(("me", "ae", "rms"), v, strict=True))
        return table
    key = "2019_table3" if paper == "2019" else f"2023_table6_{SOURCES[on]}"
    out: dict[str, Any] = {}
    for r in tables["tables"][key]["rows"]:
        out.setdefault(NAMES[r["controller"]], {}).setdefault(r["joint"], {})[
            r["metric"].lower()
        ] = r["ours"]
    return out


def _inf(x: float | None) -> float:
    return math.inf if x is None else x


def _expected_holds(row: dict[str, Any], tables: dict[str, Any], result: dict[str, Any]) -> bool:
    claim, joint, on = row["claim"], row["joint"], row["evaluated_on"]
    if claim == "printed-mrac-rows-identical":
        return all(TABLE6_2023[("MRAC", j)] == TABLE3_2019[("MRAC", j)] for j in ("hip", "knee"))
    if claim == "printed-imrac-rows-identical":
        return all(TABLE6_2023[("IMRAC", j)] == TABLE3_2019[("IMRAC", j)] for j in ("hip", "knee"))
    if claim == "printed-statistics-consistent":
        table = TABLE6_2023 if on == "printed Table 6" else TABLE3_2019
        return all(ae <= rms <= me and rms**2 <= ae * me for me, ae, rms in table.values())
    paper = claim[:4]
    if claim.endswith("gains-constant") or claim.endswith("gains-rise"):
        base, _, ctrl = on.partition(": ")
        exp = result["experiments"][f"{paper}_{SOURCES[base]}"]
        i = ("hip", "knee").index(joint)
        names = ("K", "Lambda") if paper == "2023" else ("Kp", "Ki", "Kd")
        if claim.endswith("gains-constant"):
            rec = exp.records[NAMES[ctrl]]
            rel = []
            for g in names:
                s = rec.signals[g][:, 0, i]
                g0 = exp.initial_gains[NAMES[ctrl]][joint][g]
                rel.append(float(np.max(np.abs(s - g0))) / abs(g0))
            return max(rel) < 0.05
        rec = exp.records["mrac"]
        ok = True
        for g in names:
            s = rec.signals[g][:, 0, i]
            ref = exp.initial_gains["imrac"][joint][g]
            ok &= s[0] == 0.0 and bool(np.isfinite(s[-1])) and s[-1] / ref >= 0.05
        return ok
    base, designed, _ = on.partition(f"; {DESIGNED}")
    st = _stats_from_tables(tables, paper, base if designed else on)
    if designed:
        # The same claim, evaluated for the IMRAC designed by imrac.
        st["imrac"] = st["imrac-designed"]
    if claim in ("2023-hip-rms-vs-mrac", "2023-hip-rms-vs-imrac-zn"):
        other = "mrac" if claim == "2023-hip-rms-vs-mrac" else "imrac-zn"
        claimed = 0.86 if other == "mrac" else 0.78
        r_i, r_o = st["imrac"]["hip"]["rms"], st[other]["hip"]["rms"]
        if r_i is None or r_o is None:
            return False
        band = 0.005 if on.startswith("printed") else 0.05
        assert row["ours"] == pytest.approx(1 - r_i / r_o, rel=1e-12)
        return abs(1 - r_i / r_o - claimed) <= band
    if claim == "2023-rms-order":
        r = [st[c][joint]["rms"] for c in ("imrac", "imrac-zn", "mrac")]
        return None not in r and r[0] < r[1] < r[2]
    if claim == "2023-imrac-lowest-rms":
        r = {c: _inf(st[c][joint]["rms"]) for c in ("imrac", "imrac-zn", "mrac")}
        return r["imrac"] < r["imrac-zn"] and r["imrac"] < r["mrac"]
    if claim == "2023-mrac-highest-me":
        m = {c: _inf(st[c][joint]["me"]) for c in ("imrac", "imrac-zn", "mrac")}
        return m["mrac"] > m["imrac"] and m["mrac"] > m["imrac-zn"]
    if claim == "2019-imrac-below-mrac":
        return all(
            _inf(st["imrac"][joint][m]) < _inf(st["mrac"][joint][m]) for m in ("me", "ae", "rms")
        )
    if claim == "2019-ae-below-0.05":
        ae = [st[c][joint]["ae"] for c in ("mrac", "imrac")]
        return None not in ae and max(ae) <= 0.05
    raise AssertionError(f"unknown claim {claim}")


def test_claims_recomputed_from_tables(repro: Repro) -> None:
    _, result, tables = repro
    claim_rows = tables["tables"]["claims"]["rows"]
    seen = {r["claim"] for r in claim_rows}
    assert {
        "2023-rms-order",
        "2023-imrac-lowest-rms",
        "2023-mrac-highest-me",
        "2023-hip-rms-vs-mrac",
        "2023-hip-rms-vs-imrac-zn",
        "2023-initialised-gains-constant",
        "2023-mrac-gains-rise",
        "2019-imrac-below-mrac",
        "2019-ae-below-0.05",
        "2019-imrac-gains-constant",
        "2019-mrac-gains-rise",
        "printed-mrac-rows-identical",
        "printed-imrac-rows-identical",
        "printed-statistics-consistent",
    } == seen
    for r in claim_rows:
        expect = bool(_expected_holds(r, tables, result))
        assert r["holds"] is expect, r
        assert r["verdict"] == (HOLDS if expect else NOT_HOLD)
        assert r["reason"]
    # Every claim on the walks is evaluated on the printed table and on each of our runs.
    ons = {r["evaluated_on"] for r in claim_rows if r["claim"] == "2023-rms-order"}
    assert ons == {"printed Table 6", *SOURCES}
    ons = {r["evaluated_on"] for r in claim_rows if r["claim"] == "2023-initialised-gains-constant"}
    assert ons == {f"{s}: {c}" for s in SOURCES for c in ("IMRAC", "IMRAC-ZN")}


def test_printed_table_arithmetic(repro: Repro) -> None:
    """The 2023 text's '86 % and 78 %' and the orderings, from the printed numbers by hand."""
    _, _, tables = repro
    red_mrac = 1 - 0.01318 / 0.0929  # = 0.8581
    red_zn = 1 - 0.01318 / 0.0593  # = 0.7777
    assert round(100 * red_mrac) == 86 and round(100 * red_zn) == 78
    r = one(tables, "claims", claim="2023-hip-rms-vs-mrac", evaluated_on="printed Table 6")
    assert r["paper"] == 0.86 and r["ours"] == pytest.approx(red_mrac, rel=1e-12)
    assert r["verdict"] == HOLDS
    r = one(tables, "claims", claim="2023-hip-rms-vs-imrac-zn", evaluated_on="printed Table 6")
    assert r["paper"] == 0.78 and r["ours"] == pytest.approx(red_zn, rel=1e-12)
    assert r["verdict"] == HOLDS
    # The printed knee row breaks the order the issue reads into Table 6: 0.1100 > 0.1074.
    hip = one(tables, "claims", claim="2023-rms-order", joint="hip", evaluated_on="printed Table 6")
    knee = one(
        tables, "claims", claim="2023-rms-order", joint="knee", evaluated_on="printed Table 6"
    )
    assert hip["verdict"] == HOLDS and knee["verdict"] == NOT_HOLD
    assert "0.11" in knee["reason"] and "0.1074" in knee["reason"]
    # The 2019 text: AE 'does not exceed 0.05' -- MRAC's printed 0.079 and 0.0823 do.
    for joint in ("hip", "knee"):
        r = one(tables, "claims", claim="2019-ae-below-0.05", joint=joint,
                evaluated_on="printed Table 3")  # fmt: skip
        assert r["verdict"] == NOT_HOLD
    # 2023 Table 6's MRAC row is 2019 Table 3's; the IMRAC rows share ME and AE.
    assert one(tables, "claims", claim="printed-mrac-rows-identical")["verdict"] == HOLDS
    imrac = one(tables, "claims", claim="printed-imrac-rows-identical")
    assert imrac["verdict"] == NOT_HOLD and "4 of 6" in imrac["reason"]


def test_experiment_diagnostics_independent(repro: Repro) -> None:
    """Saturation from the records; the 1 kHz loop radius of the initial gains from scipy."""
    _, result, tables = repro
    dt, tf = 1e-3, 2e-3
    rows = tables["tables"]["experiment_diagnostics"]["rows"]
    # Per joint: 2023 nonlinear and linear (MRAC, IMRAC-ZN, IMRAC, designed), 2019 (3).
    assert len(rows) == 2 * (4 + 4 + 3)
    for key, label in (("2023_nonlinear", "2023, virtual exoskeleton"),
                       ("2023_linear", "2023, identified models alone")):  # fmt: skip
        exp = result["experiments"][key]
        delay = 1 if key.endswith("nonlinear") else 0
        for ctrl in ("MRAC", "IMRAC-ZN", "IMRAC", DESIGNED):
            for i, joint in enumerate(("hip", "knee")):
                r = one(tables, "experiment_diagnostics", experiment=label, controller=ctrl,
                        joint=joint)  # fmt: skip
                rec = exp.records[NAMES[ctrl]]
                v = rec.voltage[:, 0, i]
                assert r["ours"] == pytest.approx(float(np.mean(np.abs(v) >= 0.999 * 12.0)))
                assert r["max_abs_voltage_v"] == pytest.approx(float(np.max(np.abs(v))))
                g0 = exp.initial_gains[NAMES[ctrl]][joint]
                b, *a = PLANTS_2023[joint]
                nz, dz, _ = cont2discrete(([b], a), dt, method="zoh")
                nz = np.trim_zeros(np.ravel(nz), "f")
                k, lam = g0["K"], g0["Lambda"]
                den_c = np.array([tf + dt, -tf])
                num_c = np.polyadd(k * den_c, k * lam * np.array([1.0, -1.0]))
                # A one-sample measurement delay multiplies the loop by 1/z.
                plant_side = np.polymul(np.polymul(den_c, np.ravel(dz)), [1.0] + [0.0] * delay)
                char = np.polyadd(plant_side, np.polymul(num_c, nz))
                radius = float(np.max(np.abs(np.roots(char))))
                assert r["sampled_max_abs_z_initial"] == pytest.approx(radius, rel=1e-7)
                fa = exp.frozen[NAMES[ctrl]][joint]
                assert r["frozen_stable_share"] == pytest.approx(float(np.mean(fa.stable)))
    # The printed IMRAC gains (PSO hip, GA knee) are unstable as the 1 kHz discrete PD; the
    # designed ones meet their |z| <= 0.99 on the loop they were designed for (one delay).
    for joint in ("hip", "knee"):
        r = one(tables, "experiment_diagnostics", experiment="2023, identified models alone",
                controller="IMRAC", joint=joint)  # fmt: skip
        assert r["sampled_max_abs_z_initial"] > 1.0
        r = one(tables, "experiment_diagnostics", experiment="2023, virtual exoskeleton",
                controller=DESIGNED, joint=joint)  # fmt: skip
        assert r["sampled_max_abs_z_initial"] <= 0.99 + 1e-9


def test_walking_figures_and_report(repro: Repro) -> None:
    out, _, tables = repro
    names = {f["file"] for f in tables["figures"]}
    assert {
        "fig8_2023_trajectories.png",
        "fig9_2023_errors.png",
        "fig10_2023_voltages.png",
        "fig11_2023_gains.png",
        "fig10_2019_gains.png",
        "fig11_2019_trajectories_errors.png",
        "fig12_2019_voltages.png",
    } <= names
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "## Walking experiments: what the numbers say" in text
    assert "The printed tables share their numbers" in text
    assert f"{TEST_WALK_S:g} s (shortened from the 2023 walk's 78 s)" in text
