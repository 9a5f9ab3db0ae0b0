"""``imrac identify`` and ``imrac excite`` end to end: records generated independently of the
code under test (scipy's own ZOH discretisation and ``lfilter`` of the papers' coefficients)
come back as the preset; a saved model works as ``--plant file:M``; a real excitation of the
virtual exoskeleton identifies from its CSV and from its session alike; and every bad input
ends with one line on stderr, exit status 2 and nothing written."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.signal

from imrac.cli import main
from imrac.plants import PRESETS
from imrac.runtime.loop import Sample
from imrac.store import SessionRecorder

from .cli_helpers import usage_error

DT = 1e-3
HIP = PRESETS["amiri2023:hip"]
# The preset's coefficients as printed in the paper (Amiri et al. 2023, Table 2).
HIP_B = 26.4499
HIP_A = [0.001, 0.2362, 1.606, 4.6603]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
STEP = ["--controller", "pd", "--gains", "K=1,Lambda=0.1", "--json"]


# ------------------------------------------------------------------------------- helpers


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    doc: dict[str, Any] = json.loads(out)
    return doc


def files(root: Path) -> set[Path]:
    return set(root.rglob("*"))


def hip_record(n: int, seed: int = 3, bit: int = 100, amp: float = 0.05) -> tuple:
    """Times, a PRBS of ``±amp`` (bits of ``bit`` samples, at rest at both ends) and the
    preset hip's angle from scipy's ZOH discretisation: independent of imrac's simulation."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-amp, amp], size=n // bit + 1), bit)[:n]
    u[: n // 20] = 0.0
    u[-(n // 20) :] = 0.0
    return (np.arange(n) * DT, u, response(u))


def response(u: np.ndarray) -> np.ndarray:
    bd, ad, _ = scipy.signal.cont2discrete(([HIP_B], HIP_A), DT, method="zoh")
    return np.asarray(scipy.signal.lfilter(np.ravel(bd), ad, u))


def write_csv(path: Path, header: str, *columns: np.ndarray) -> Path:
    rows = "".join(
        ",".join(repr(float(c[k])) for c in columns) + "\n" for k in range(len(columns[0]))
    )
    path.write_text(header + "\n" + rows, encoding="utf-8")
    return path


def close(a: Any, b: Any, rel: float) -> bool:
    """Recursive comparison of two JSON values (numbers within ``rel``, or 1e-12 absolute)."""
    if isinstance(a, dict):
        return (
            isinstance(b, dict) and a.keys() == b.keys() and all(close(a[k], b[k], rel) for k in a)
        )
    if isinstance(a, list):
        return (
            isinstance(b, list)
            and len(a) == len(b)
            and all(close(x, y, rel) for x, y in zip(a, b, strict=True))
        )
    if isinstance(a, bool) or a is None or isinstance(a, str):
        return bool(a == b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


@pytest.fixture
def workdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture(scope="module")
def hip_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t, u, y = hip_record(10_000)
    return write_csv(tmp_path_factory.mktemp("rec") / "hip.csv", "t_s,voltage_v,angle_rad", t, u, y)


def assert_preset(doc: dict[str, Any], rel: float = 1e-6) -> None:
    assert len(doc["a"]) == 4 and doc["a"][0] == 0.001
    assert doc["b"] == pytest.approx(HIP_B, rel=rel)
    assert doc["a"] == pytest.approx(HIP_A, rel=rel)
    assert doc["stable"] is True
    assert doc["fit_pct"] >= 99.9


# ------------------------------------------------------------------- identify: positive


def test_reference_record_is_the_preset() -> None:
    # The reference itself: its static gain is b / a4 (closed form) and it is not trivial.
    _, u, y = hip_record(10_000)
    assert HIP.b == HIP_B and list(HIP.den) == HIP_A
    dc = response(np.full(20_000, 1.0))[-1]
    assert dc == pytest.approx(HIP_B / HIP_A[-1], rel=1e-6)
    assert np.ptp(y) > 0.1 and set(np.unique(u)) == {-0.05, 0.0, 0.05}


def test_identify_save_plot_and_use_as_plant(
    capsys: pytest.CaptureFixture[str], workdir: Path, hip_csv: Path
) -> None:
    doc = run_json(
        capsys, "identify", "--data", str(hip_csv), "--json", "--save", "m.json", "--plot", "p.png"
    )
    assert_preset(doc)
    assert doc["method"] == "oe" and doc["order"] == 3 and doc["fix_a1"] == 0.001
    assert doc["n_samples"] == 10_000 and doc["dt_s"] == pytest.approx(DT, rel=1e-12)
    assert doc["fit_validation_pct"] >= 99.9 and doc["fit_estimation_pct"] >= 99.9
    assert (workdir / "p.png").read_bytes()[:8] == PNG_MAGIC
    model = json.loads((workdir / "m.json").read_text(encoding="utf-8"))
    assert model["b"] == doc["b"] and model["a"] == doc["a"]
    # The saved model as a plant: its step response is the preset's.
    ours = run_json(capsys, "step", "--plant", "file:m.json", *STEP)
    theirs = run_json(capsys, "step", "--plant", "amiri2023:hip", *STEP)
    assert ours.pop("plant") == "file:m.json" and theirs.pop("plant") == "amiri2023:hip"
    assert ours["stable"] is True and ours["rise_time_s"] > 0
    assert close(ours, theirs, 1e-6), (ours, theirs)


def test_identify_free_leading_coefficient(
    capsys: pytest.CaptureFixture[str], hip_csv: Path
) -> None:
    doc = run_json(capsys, "identify", "--data", str(hip_csv), "--json", "--fix-a1", "free")
    assert doc["a"][-1] == 1.0 and doc["fix_a1"] is None
    # The same model scaled so that the constant term is 1: b is the static gain.
    assert doc["b"] == pytest.approx(HIP_B / HIP_A[-1], rel=1e-6)
    assert doc["a"] == pytest.approx([c / HIP_A[-1] for c in HIP_A], rel=1e-6)
    assert doc["fit_pct"] >= 99.9


def test_identify_second_order(capsys: pytest.CaptureFixture[str], hip_csv: Path) -> None:
    doc = run_json(capsys, "identify", "--data", str(hip_csv), "--json", "--order", "2")
    assert doc["order"] == 2 and len(doc["a"]) == 3 and doc["a"][0] == 0.001
    assert doc["stable"] is True
    # Too low an order cannot fit third-order data exactly, but the static gain is there.
    assert 90.0 <= doc["fit_pct"] < 99.9
    assert doc["b"] / doc["a"][-1] == pytest.approx(HIP_B / HIP_A[-1], rel=0.01)


def test_identify_arx(capsys: pytest.CaptureFixture[str], hip_csv: Path) -> None:
    doc = run_json(capsys, "identify", "--data", str(hip_csv), "--json", "--method", "arx")
    assert doc["method"] == "arx"
    assert_preset(doc)


def test_identify_pso_is_seeded(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    t, u, y = hip_record(5000, seed=7, bit=80)
    f = write_csv(tmp_path / "short.csv", "t_s,voltage_v,angle_rad", t, u, y)
    argv = ["identify", "--data", str(f), "--json", "--method", "pso", "--seed", "1"]
    doc = run_json(capsys, *argv)
    assert doc["method"] == "pso" and doc["evaluations"] > 0
    assert_preset(doc)
    again = run_json(capsys, *argv)
    assert again["b"] == doc["b"] and again["a"] == doc["a"]


def test_identify_angle_in_degrees(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    t, u, y = hip_record(10_000)
    f = write_csv(tmp_path / "deg.csv", "t_s,voltage_v,angle_deg", t, u, np.degrees(y))
    assert_preset(run_json(capsys, "identify", "--data", str(f), "--json"))


def test_identify_duty_and_direction(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    n = 10_000
    sign = np.repeat(rng.choice([-1.0, 1.0], size=n // 100 + 1), 100)[:n]
    duty = np.where(np.arange(n) < n // 20, 0.0, 3.0)
    direction = (sign < 0).astype(float)  # direction 1 = negative voltage
    u = np.where(direction == 1, -1.0, 1.0) * duty / 255.0 * 12.0
    y = response(u)
    f = write_csv(
        tmp_path / "pwm.csv", "t_s,duty,direction,angle_rad", np.arange(n) * DT, duty, direction, y
    )
    assert_preset(run_json(capsys, "identify", "--data", str(f), "--json"))


def test_identify_text_summary(
    capsys: pytest.CaptureFixture[str], workdir: Path, hip_csv: Path
) -> None:
    code, out, err = run(capsys, "identify", "--data", str(hip_csv), "--save", "m.json")
    assert code == 0 and err == ""
    assert out.startswith("oe: b = 26.4499") and "stable: True" in out
    assert "file:m.json" in out and (workdir / "m.json").is_file()


def test_identify_a_session_with_jittered_times(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A session's t_s are the loop's start times (jitter of ~0.1 ms at 1 kHz); identification
    # uses the nominal k / rate, as the CSV of `imrac excite` does.
    # The applied voltage is read from the duty sent: use an input one duty step (12/255 V)
    # high, so the duty represents it exactly.
    t, u, y = hip_record(3000, seed=5, amp=12.0 / 255.0)
    jitter = np.random.default_rng(0).uniform(0.0, 2e-4, t.size)
    db = tmp_path / "s.db"
    rec = SessionRecorder(str(db), {"device": "virtual", "controller": "x", "rate_hz": 1e3})
    z = np.zeros(4)
    for k in range(t.size):
        q = np.array([0.0, 0.0, y[k], 0.0])
        v = np.array([0.0, 0.0, u[k], 0.0])
        duty = (0, 0, round(abs(u[k]) / 12.0 * 255.0), 0)
        direction = (0, 0, int(u[k] < 0), 0)
        rec.append(Sample(k, t[k] + jitter[k], z, q, v, v, duty, direction, np.zeros(0), 0, 0))
    rec.close("completed", {"samples": t.size})
    doc = run_json(
        capsys, "identify", "--data", str(db), "--session", "1", "--joint", "right_hip", "--json"
    )
    assert doc["n_samples"] == 3000
    assert_preset(doc)


# ------------------------------------------------------------------ identify: bad input


def _bad_csvs(root: Path) -> dict[str, tuple[Path, list[str]]]:
    t, u, y = hip_record(1000, bit=50)
    h = "t_s,voltage_v,angle_rad"
    t_swap = t.copy()
    t_swap[[400, 401]] = t_swap[[401, 400]]
    y_nan = y.copy()
    y_nan[500] = np.nan
    gap = np.ones(t.size, dtype=bool)
    gap[600] = False
    sat = np.where(np.arange(t.size) % 400 < 200, 12.0, -12.0)
    cases = {
        "non-monotonic": ((t_swap, u, y), h, ["not strictly increasing", "401"]),
        "gap": ((t[gap], u[gap], y[gap]), h, ["gap", "uniform"]),
        "nan": ((t, u, y_nan), h, ["angle_rad", "not finite", "500"]),
        "constant-voltage": ((t, np.full(t.size, 0.5), y), h, ["voltage is constant"]),
        "saturated": ((t, sat, response(sat)), h, ["saturated", "12"]),
        "too-short": ((t[:150], u[:150], y[:150]), h, ["too short", "150"]),
        "no-angle": ((t, u, y), "t_s,voltage_v,position", ["angle_rad"]),
        "no-voltage": ((t, u, y), "t_s,current_a,angle_rad", ["voltage_v"]),
    }
    root.mkdir()
    return {
        name: (write_csv(root / f"{name}.csv", header, *cols), words)
        for name, (cols, header, words) in cases.items()
    }


def test_identify_rejects_bad_records(capsys: pytest.CaptureFixture[str], workdir: Path) -> None:
    cases = _bad_csvs(workdir / "data")
    before = files(workdir)
    for name, (path, words) in cases.items():
        argv = ["identify", "--data", str(path), "--json", "--save", "m.json", "--plot", "p.png"]
        line = usage_error(capsys, argv, *words)
        assert path.name in line, (name, line)
    assert files(workdir) == before


def test_identify_names_a_bad_cell_once(capsys: pytest.CaptureFixture[str], workdir: Path) -> None:
    Path("cell.csv").write_text("t_s,voltage_v,angle_rad\n0,1,x\n", encoding="utf-8")
    line = usage_error(capsys, ["identify", "--data", "cell.csv"], "line 2", "not a number")
    assert line.count("cell.csv") == 1, line


@pytest.mark.parametrize(
    ("extra", "words"),
    [
        (["--order", "0"], ["order", "0"]),
        (["--order", "9"], ["order", "9"]),
        (["--fix-a1", "-1"], ["fix_a1", "positive"]),
        (["--fix-a1", "abc"], ["--fix-a1", "abc"]),
        (["--fix-a1", "nan"], ["fix_a1"]),
        (["--validate", "0.95"], ["--validate", "0.95"]),
        (["--validate", "-0.1"], ["--validate", "-0.1"]),
        (["--method", "magic"], ["--method", "magic"]),
        (["--seed", "-1"], ["--seed"]),
        (["--plot", "x.jpg"], ["--plot", ".png"]),
        (["--save", "x.txt"], ["--save", ".json"]),
        (["--save", "nodir/m.json"], ["--save", "nodir"]),
        (["--plot", "nodir/p.png"], ["--plot", "nodir"]),
    ],
)
def test_identify_rejects_bad_options(
    capsys: pytest.CaptureFixture[str],
    workdir: Path,
    hip_csv: Path,
    extra: list[str],
    words: list[str],
) -> None:
    argv = ["identify", "--data", str(hip_csv), "--json", "--save", "m.json", "--plot", "p.png"]
    # The last of a repeated option wins: the bad value replaces the good output path.
    usage_error(capsys, [*argv, *extra], *words)
    assert files(workdir) == set()


def test_identify_rejects_bad_sources(
    capsys: pytest.CaptureFixture[str], workdir: Path, hip_csv: Path
) -> None:
    db = workdir / "s.db"
    rec = SessionRecorder(str(db), {"device": "virtual", "controller": "pd", "rate_hz": 1e3})
    z = np.zeros(4)
    for k in range(5):
        rec.append(Sample(k, k * DT, z, z, z, z, (0,) * 4, (0,) * 4, np.zeros(0), 0, 0))
    rec.close("completed", {"samples": 5})
    before = files(workdir)
    out = ["--json", "--save", "m.json", "--plot", "p.png"]
    usage_error(capsys, ["identify", "--data", "missing.csv", *out], "missing.csv")
    usage_error(capsys, ["identify", "--data", str(db), *out], "--session")
    usage_error(capsys, ["identify", "--data", str(db), "--session", "99", *out], "99")
    usage_error(
        capsys, ["identify", "--data", str(db), "--session", "1", "--joint", "hip", *out], "--joint"
    )
    usage_error(capsys, ["identify", "--data", str(db), "--session", "1", *out], "too short")
    usage_error(capsys, ["identify", "--data", str(workdir), *out], "--data")
    assert files(workdir) == before
    # A CSV given as a session store: one line (sqlalchemy's "Background on this error" cut).
    usage_error(capsys, ["identify", "--data", str(hip_csv), "--session", "1", *out], "database")
    assert files(workdir) == before


# ------------------------------------------------------- excite -> identify, end to end


@pytest.fixture(scope="module")
def excited(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    root = tmp_path_factory.mktemp("excite")
    db, out = root / "ex.db", root / "ex.csv"
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = main(
            ["excite", "--device", "virtual", "--joint", "left_hip", "--duration", "6",
             "--record", str(db), "--out", str(out), "--json"]
        )  # fmt: skip
    assert code == 0, err.getvalue()
    return db, out, json.loads(buf.getvalue())


def test_excite_writes_a_record(excited: tuple[Path, Path, dict[str, Any]]) -> None:
    _, out, summary = excited
    assert summary["final_state"] == "completed"
    assert summary["samples_recorded"] == 6000 and summary["session_id"] == 1
    assert summary["joint"] == "left_hip" and summary["signal"] == "prbs"
    with out.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t_s", "voltage_v", "angle_rad"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (6000, 3)
    assert np.allclose(data[:, 0], np.arange(6000) * DT, rtol=0, atol=1e-9)
    # One 8-bit PWM step (0.047 V) either way, at rest (0 V) at both ends.
    step = 12.0 / 255.0  # the applied voltage: one 8-bit duty step, not the 0.047 V asked
    assert set(np.round(np.unique(data[:, 1]), 12)) <= {round(-step, 12), 0.0, round(step, 12)}
    assert np.all(data[:300, 1] == 0) and np.all(data[-300:, 1] == 0)
    assert np.ptp(data[:, 2]) > 0.05


def test_identify_from_session_and_csv_agree(
    capsys: pytest.CaptureFixture[str], excited: tuple[Path, Path, dict[str, Any]]
) -> None:
    db, out, _ = excited
    from_db = run_json(
        capsys, "identify", "--data", str(db), "--session", "1", "--joint", "left_hip", "--json"
    )
    from_csv = run_json(capsys, "identify", "--data", str(out), "--json")
    for doc in (from_db, from_csv):
        assert doc["n_samples"] == 6000 and doc["stable"] is True
        assert len(doc["a"]) == 4 and doc["a"][0] == 0.001
        # Observed 95-98 % validation fit on 6 s records (97 % from 20 s); the bound leaves
        # room for the wall-clock jitter of the virtual device on a loaded machine.
        assert doc["fit_pct"] >= 85.0, doc["fit_pct"]
        # The leg's small-angle behaviour is the preset's: the static gain comes back
        # (observed within 2 %).
        assert doc["b"] / doc["a"][-1] == pytest.approx(HIP_B / HIP_A[-1], rel=0.15)
    # The same samples either way: the same model.
    assert from_db["b"] == pytest.approx(from_csv["b"], rel=1e-9)
    assert from_db["a"] == pytest.approx(from_csv["a"], rel=1e-9)
    assert from_db["fit_pct"] == pytest.approx(from_csv["fit_pct"], rel=1e-9)


def test_identify_session_needs_a_full_joint_name(
    capsys: pytest.CaptureFixture[str], excited: tuple[Path, Path, dict[str, Any]], workdir: Path
) -> None:
    db, _, _ = excited
    argv = ["identify", "--data", str(db), "--session", "1", "--joint", "hip", "--save", "m.json"]
    usage_error(capsys, argv, "--joint", "left_hip")
    assert files(workdir) == set()


# -------------------------------------------------------------------- excite: bad input


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--device", "bogus", "--out", "a.csv", "--record", "a.db"], ["bogus"]),
        (["--joint", "elbow", "--out", "a.csv", "--record", "a.db"], ["--joint"]),
        (["--signal", "sine", "--out", "a.csv", "--record", "a.db"], ["--signal", "sine"]),
        (["--amplitude-v", "0", "--out", "a.csv", "--record", "a.db"], ["--amplitude-v"]),
        (["--amplitude-v", "13", "--out", "a.csv", "--record", "a.db"], ["12 V"]),
        (["--duration", "0", "--out", "a.csv", "--record", "a.db"], ["--duration"]),
        ([], ["--out", "--record"]),
        (["--out", "x.txt", "--record", "a.db"], ["--out", ".csv"]),
        (["--offset-v", "nan", "--out", "a.csv", "--record", "a.db"], ["--offset-v", "finite"]),
        (["--offset-v", "11.99", "--out", "a.csv", "--record", "a.db"], ["12 V"]),
        (["--rate", "nan", "--out", "a.csv", "--record", "a.db"], ["--rate"]),
        (["--seed", "-1", "--out", "a.csv", "--record", "a.db"], ["--seed"]),
        (["--out", "nodir/a.csv"], ["--out", "nodir"]),
        (["--record", "nodir/a.db", "--duration", "0.1"], ["nodir/a.db"]),
    ],
)
def test_excite_rejects_bad_input(
    capsys: pytest.CaptureFixture[str], workdir: Path, argv: list[str], words: list[str]
) -> None:
    usage_error(capsys, ["excite", "--json", *argv], *words)
    assert files(workdir) == set()


# ------------------------------------------------------------- --plant file:model.json


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (None, ["cannot read", "/nonexistent.json"]),
        ("{not json", ["not JSON"]),
        ('{"b": 26.4499}', ["'b' and 'a'"]),
        ("[26.4499, 0.001, 0.2362, 1.606, 4.6603]", ["'b' and 'a'"]),
        ('{"b": 26.4499, "a": [0.2362, 1.606, 4.6603]}', ["4 coefficients"]),
        ('{"b": "x", "a": [0.001, 0.2362, 1.606, 4.6603]}', ["numbers"]),
    ],
)
def test_step_rejects_bad_model_files(
    capsys: pytest.CaptureFixture[str], workdir: Path, content: str | None, words: list[str]
) -> None:
    path = "/nonexistent.json"
    if content is not None:
        path = "m.json"
        Path(path).write_text(content, encoding="utf-8")
    before = files(workdir)
    usage_error(capsys, ["step", "--plant", f"file:{path}", *STEP, "--plot", "p.png"], *words)
    assert files(workdir) == before
