"""``imrac experiment gait``: JSON contract, outputs, and the bad-input cases of the issue."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from imrac.cli import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_contract_and_outputs(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "exp"
    code, out, err = run(
        capsys, "experiment", "gait", "--truth", "linear", "--duration", "2",
        "--controllers", "mrac,imrac,pd", "--json", "--out", str(out_dir),
    )  # fmt: skip
    assert code == 0, err
    rec = json.loads(out)
    assert set(rec["results"]) == {"mrac", "imrac", "pd"}
    for c in rec["results"].values():
        for j in ("hip", "knee"):
            assert set(c[j]) >= {"me", "ae", "rms"}
    assert isinstance(rec["max_abs_voltage_v"], float) and rec["diverged"] == []
    names = {p.name for p in out_dir.iterdir()}
    assert {"stats.json", "trajectories.png", "errors.png", "voltages.png", "gains.png"} <= names
    assert json.loads((out_dir / "stats.json").read_text())["results"] == rec["results"]


def test_text_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "experiment", "gait", "--plant", "amiri2019", "--truth", "linear",
        "--duration", "1", "--controllers", "imrac",
    )  # fmt: skip
    assert code == 0 and "imrac" in out and "RMS" in out


def _csv(tmp_path: Path, knee_deg: float) -> Path:
    p = tmp_path / "ref.csv"
    p.write_text(f"t_s,hip_deg,knee_deg\n0,0,0\n0.5,10,{knee_deg}\n1.0,0,0\n")
    return p


@pytest.mark.parametrize(
    ("extra", "msg"),
    [
        (["--rates=K=-1,Lambda=1"], ">= 0"),
        (["--controllers", "mrac,lqr"], "unknown controller"),
        (["--plant", "amiri2020"], "invalid choice: 'amiri2020'"),
        (["--reference-model", "1/1,-1,2"], "not stable"),
        (["--reference-model", "1,2"], "NUM/DEN"),
        (["--amplitude", "3"], "--amplitude"),
        (["--duration=-5"], "--duration"),
        (["--seed=-1"], "--seed"),
        (["--trajectory-csv", "KNEE_OUT"], "knee"),
        (["--trajectory-csv", "/nonexistent.csv"], "not a readable file"),
        (["--plant", "amiri2019", "--rates", "K=1,Lambda=1"], "known: Kp, Ki, Kd"),
        (["--rates", "K=1"], "missing Lambda"),
        (["--rates", "1,1"], "NAME=VALUE"),
        (["--rates", "hip:K=1,Lambda=1"], "needed for knee"),
        (["--reference-model", "2020"], "NUM/DEN"),
        (["--stride", "0.001"], "stride"),
    ],
)
def test_bad_input(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, extra: list[str], msg: str
) -> None:
    extra = [str(_csv(tmp_path, 200.0)) if e == "KNEE_OUT" else e for e in extra]
    out_dir = tmp_path / "out"
    code, out, err = run(
        capsys, "experiment", "gait", "--truth", "linear", "--duration", "1", *extra,
        "--out", str(out_dir),
    )  # fmt: skip
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0], err
    assert not out_dir.exists()  # nothing half-written


def test_out_is_a_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    code, _, err = run(capsys, "experiment", "gait", "--duration", "1", "--out", str(f))
    assert code == 2 and "not a directory" in err


def test_unwritable_out_refused_before_simulating(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "experiment", "gait", "--duration", "1", "--out", "/proc/x/y")
    assert code == 2 and out == "" and "--out" in err and len(err.strip().splitlines()) == 1


def test_reference_model_selectable(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(
        capsys, "experiment", "gait", "--truth", "linear", "--duration", "1",
        "--controllers", "imrac-zn", "--reference-model", "2019", "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["frozen_gain"]["imrac-zn"]["hip"]["poles"]
