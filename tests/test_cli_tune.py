"""``imrac tune``: JSON contract and every bad-input case of the tuning issue."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from imrac.cli import main


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_tune_zn_json_contract(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "zn.png"
    code, out, err = run(
        capsys, "tune", "--plant", "amiri2019:knee", "--method", "zn", "--controller", "pid",
        "--json", "--plot", str(png),
    )  # fmt: skip
    assert code == 0, err
    rec = json.loads(out)
    for key in ("gains", "objective", "evaluations", "wall_time_s", "history", "kcr", "tu_s",
                "kcr_analytic", "tu_analytic_s"):  # fmt: skip
        assert key in rec, key
    assert set(rec["gains"]) == {"Kp", "Ki", "Kd"}
    assert abs(rec["kcr"] - rec["kcr_analytic"]) <= 0.01
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_tune_pso_with_bounds_and_budget(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(
        capsys, "tune", "--plant", "amiri2023:hip", "--method", "pso", "--bounds",
        "K=0:2,Lambda=0:5", "--population", "10", "--iterations", "5", "--seed", "3", "--json",
    )  # fmt: skip
    assert code == 0, err
    rec = json.loads(out)
    assert rec["evaluations"] == 10 * 6 and len(rec["history"]) == 6
    assert 0 <= rec["gains"]["K"] <= 2 and 0 <= rec["gains"]["Lambda"] <= 5
    again = json.loads(run(capsys, "tune", "--plant", "amiri2023:hip", "--method", "pso",
                           "--bounds", "K=0:2,Lambda=0:5", "--population", "10",
                           "--iterations", "5", "--seed", "3", "--json")[1])  # fmt: skip
    assert again["gains"] == rec["gains"]


def test_tune_relay_text(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "tune", "--plant", "amiri2023:knee", "--method", "relay")
    assert code == 0 and "Kcr" in out


BAD = [
    (["--method", "annealing"], "invalid choice"),
    (["--method", "ga", "--bounds", "K=3:1,Lambda=0:1"], "above upper"),
    (["--method", "ga", "--bounds", "K=0:1"], "missing Lambda"),
    (["--method", "ga", "--bounds", "K=0-1,Lambda=0:1"], "NAME=LO:HI"),
    (["--method", "ga", "--bounds", "Kp=0:1,Lambda=0:1"], "not a gain"),
    (["--method", "ga", "--bounds", "K=0:1,K=0:2,Lambda=0:1"], "twice"),
    (["--method", "ga", "--population", "1"], "--population"),
    (["--method", "pso", "--iterations", "0"], "--iterations"),
    (["--method", "ga", "--seed", "1.5"], "must be an integer"),
    (["--method", "ga", "--seed", "abc"], "must be an integer"),
    (["--method", "ga", "--seed", "-2"], "--seed"),
    (["--method", "zn", "--population", "5"], "apply to ga"),
    (["--method", "zn", "--plant", "nosuch"], "unknown plant"),
    (["--method", "zn", "--dt", "0"], "positive"),
    (["--method", "zn", "--objective", "mse"], "invalid choice"),
]


@pytest.mark.parametrize(("extra", "msg"), BAD, ids=[b[1] for b in BAD])
def test_tune_bad_input(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, extra: list[str], msg: str
) -> None:
    argv = ["tune", "--plant", "amiri2023:hip"]
    if "--plant" in extra:
        argv = ["tune"]
    png = tmp_path / "x.png"
    code, out, err = run(capsys, *argv, *extra, "--plot", str(png))
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0], err
    assert not png.exists()
