"""Command line: outputs, JSON keys, and every bad-input case of the foundation issue."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from imrac.cli import main

STEP = [
    "step",
    "--plant",
    "amiri2023:hip",
    "--controller",
    "pd",
    "--gains",
    "K=1.6017,Lambda=2.1741",
]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plants_json_lists_presets_with_poles(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plants", "--json")
    assert code == 0
    data = json.loads(out)
    names = {d["name"] for d in data}
    assert names == {"amiri2019:hip", "amiri2019:knee", "amiri2023:hip", "amiri2023:knee"}
    hip = next(d for d in data if d["name"] == "amiri2023:hip")
    assert hip["b"] == 26.4499 and hip["a"] == [0.001, 0.2362, 1.606, 4.6603]
    assert len(hip["poles"]) == 3 and all(p[0] < 0 for p in hip["poles"])


def test_plants_table(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "plants")
    assert code == 0 and "amiri2019:knee" in out and "52.1017" in out


def test_step_json_has_required_keys(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, *STEP, "--json")
    assert code == 0, err
    rec = json.loads(out)
    for key in (
        "rise_time_s", "settling_time_s", "overshoot_pct", "steady_state_error",
        "ae", "iae", "ise", "itae", "stable", "poles",
    ):  # fmt: skip
        assert key in rec
    assert rec["stable"] is True
    # Closed-form DC gain of K b / (a4 + K b): steady-state error = a4 / (a4 + K b).
    assert rec["steady_state_error"] == pytest.approx(
        4.6603 / (4.6603 + 1.6017 * 26.4499), rel=1e-9
    )


def test_step_pid_sampled_with_plot(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "step.png"
    code, out, err = run(
        capsys, "step", "--plant", "amiri2019:knee", "--controller", "pid",
        "--gains", "Kp=2.1933,Ki=3.9952,Kd=0.1823", "--sampled", "--t-end", "3",
        "--encoder-cpr", "4096", "--json", "--plot", str(png),
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["pole_plane"] == "z"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unstable_step_reports_nulls(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(
        capsys, "step", "--plant", "amiri2019:hip", "--controller", "pd",
        "--gains", "K=100,Lambda=0", "--json", "--t-end", "1",
    )  # fmt: skip
    assert code == 0
    rec = json.loads(out)
    assert rec["stable"] is False and rec["itae"] is None and rec["rise_time_s"] is None


BAD = [
    (["--plant", "nosuch:hip"], "unknown plant"),
    (["--plant", "nan,0.001,0.2,1.6,4.6"], "not finite"),
    (["--plant", "26,0.001,-0.2,1.6,4.6"], "must be positive"),
    (["--plant", "26,0.001,0,1.6,4.6"], "must be positive"),
    (["--plant", "26,0.001,abc,1.6,4.6"], "not a number"),
    (["--controller", "lqr"], "invalid choice"),
    (["--gains", "K=1,Mu=2"], "unknown gain name"),
    (["--gains", "Kp=1,Ki=2,Kd=3"], "do not belong"),
    (["--gains", "K=1"], "needs gain"),
    (["--gains", "K=nan,Lambda=1"], "finite"),
    (["--gains", "K1"], "NAME=VALUE"),
    (["--dt", "0"], "dt must be positive"),
    (["--dt", "-0.001"], "dt must be positive"),
    (["--dt", "2", "--t-end", "1"], "longer than"),
    (["--t-end", "0"], "t_end must be positive"),
    (["--dt", "abc"], "must be a number"),
    (["--encoder-cpr", "4096"], "need --sampled"),
    (["--t-end", "1e9"], "samples"),
    (["--dt", "1e-320"], "samples"),
    (["--plant", "1e300,1,1,1,1"], "outside"),
    (["--sampled", "--noise-std-rad", "0.01", "--seed", "-1"], "--seed"),
    (["--sampled", "--delay-samples", "100000"], "--delay-samples"),
    (["--pwm-bits", "40", "--sampled"], "pwm_bits"),
]


def _with(override: list[str]) -> list[str]:
    argv = list(STEP)
    for i in range(0, len(override), 2):
        flag = override[i]
        if flag in argv:
            argv[argv.index(flag) + 1] = override[i + 1]
        else:
            argv += override[i : i + 2]
    return argv


@pytest.mark.parametrize(("override", "msg"), BAD, ids=[b[1] for b in BAD])
def test_bad_input_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, override: list[str], msg: str
) -> None:
    png = tmp_path / "out.png"
    code, out, err = run(capsys, *_with(override), "--plot", str(png))
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert msg in lines[0] and "Traceback" not in err
    assert not png.exists()


@pytest.mark.parametrize("where", ["missing-dir/x.png", "isdir.png", "x.txt"])
def test_unwritable_plot_path_is_refused_before_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, where: str
) -> None:
    (tmp_path / "isdir.png").mkdir()
    code, out, err = run(capsys, *STEP, "--plot", str(tmp_path / where))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "--plot" in err


def test_unstable_loop_can_be_plotted(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "diverging.png"
    code, out, err = run(
        capsys, "step", "--plant", "amiri2023:hip", "--controller", "pd",
        "--gains", "K=-1,Lambda=1", "--plot", str(png), "--json",
    )  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["stable"] is False
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert png.stat().st_mode & 0o044  # readable by others, like any file the user writes


def test_missing_command_is_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1


def test_entry_point_subprocess_bad_input() -> None:
    # The installed console entry point, not just main(): exit status and one stderr line.
    proc = subprocess.run(
        [sys.executable, "-m", "imrac", "step", "--plant", "x", "--controller", "pd",
         "--gains", "K=1,Lambda=1"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "unknown plant" in proc.stderr


def test_demo_writes_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(capsys, "demo", "--out", str(tmp_path / "demo"))
    assert code == 0, err
    assert "amiri2023:knee" in out and "ITAE" in out
    assert (tmp_path / "demo" / "step_responses.png").read_bytes()[:4] == b"\x89PNG"
