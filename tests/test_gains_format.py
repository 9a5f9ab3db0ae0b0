"""The one text format of gains (issue #17): ``NAME=VALUE,...`` and, per joint,
``hip:NAME=VALUE,...;knee:...``, read by every flag that takes gains (``step --gains``,
``run --gains``, ``experiment gait --rates``) and written by ``tune`` and ``design``, so that
what one command prints another reads back, bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imrac.cli import main
from imrac.control import (
    ControllerError,
    format_gains,
    format_joint_gains,
    parse_gains,
    parse_joint_gains,
)

PD = ("K", "Lambda")


def test_format_and_parse_round_trip_bit_for_bit() -> None:
    rng = np.random.default_rng(17)
    values = [0.1 + 0.2, 1e-300, 5e-324, 1.7976931348623157e308, -0.0, 19.9215, 1 / 3]
    values += list(rng.normal(size=50) * 10.0 ** rng.integers(-12, 12, size=50))
    for k, lam in zip(values[::2], values[1::2], strict=False):
        g = {"K": k, "Lambda": lam}
        back = parse_gains(format_gains(g), PD)
        assert [np.float64(v).tobytes() for v in back.values()] == [
            np.float64(v).tobytes() for v in g.values()
        ]
    per_joint = {"hip": {"K": 5.3422, "Lambda": 19.9215}, "knee": {"K": 2.7725, "Lambda": 8.9246}}
    assert parse_joint_gains(format_joint_gains(per_joint), PD) == per_joint


def test_joint_gains_read_by_name_in_the_laws_order() -> None:
    # Names in any order and case; the result in the order asked for.
    got = parse_joint_gains("knee:lambda=8.9,k=2.7; hip:Lambda=19.9,K=5.3", PD)
    assert got == {"hip": {"K": 5.3, "Lambda": 19.9}, "knee": {"K": 2.7, "Lambda": 8.9}}
    assert list(got["knee"]) == ["K", "Lambda"]
    # No joint: the same gains for both.
    assert parse_joint_gains("Kp=1,Ki=2,Kd=3", ("Kp", "Ki", "Kd")) == {
        "hip": {"Kp": 1.0, "Ki": 2.0, "Kd": 3.0}, "knee": {"Kp": 1.0, "Ki": 2.0, "Kd": 3.0},
    }  # fmt: skip


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            "hip=5.34,19.9;knee=2.77,8.92",
            ["name each one", "hip:K=..,Lambda=..;knee:K=..,Lambda=.."],
        ),
        ("hip:K=1,Lambda=2", ["needed for knee"]),
        ("hip:K=1;knee:K=1,Lambda=2", ["missing Lambda"]),
        ("ankle:K=1,Lambda=2;hip:K=1,Lambda=2", ["unknown joint 'ankle'"]),
        ("hip:K=1,Lambda=2;hip:K=1,Lambda=2;knee:K=1,Lambda=1", ["hip given twice"]),
        ("K=1,Lambda=2;knee:K=1,Lambda=1", ["knee given twice"]),
        ("hip:K=1,K=2,Lambda=1;knee:K=1,Lambda=1", ["K given twice"]),
        ("hip:Kp=1,Lambda=1;knee:K=1,Lambda=1", ["unknown gain name 'Kp'", "K, Lambda"]),
        ("hip:K=inf,Lambda=1;knee:K=1,Lambda=1", ["must be finite"]),
        ("hip:K=x,Lambda=1;knee:K=1,Lambda=1", ["not a number"]),
        ("", ["needed for hip, knee"]),
    ],
)
def test_joint_gains_refused_with_what_is_wrong(text: str, words: list[str]) -> None:
    with pytest.raises(ControllerError) as err:
        parse_joint_gains(text, PD)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_what_tune_prints_step_reads_back(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--plant", "amiri2023:hip", "--method", "zn", "--json"]) == 0
    tuned = json.loads(capsys.readouterr().out)["gains"]
    assert main(["tune", "--plant", "amiri2023:hip", "--method", "zn"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    printed = line.rsplit(" ", 1)[1]  # "amiri2023:hip: zn -> pd K=...,Lambda=..."
    assert parse_gains(printed, PD) == tuned  # every digit
    assert main(["step", "--plant", "amiri2023:hip", "--controller", "pd", "--gains", printed,
                 "--json", "--t-end", "1"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["gains"] == tuned


def _gait(capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, object]:
    code = main(["experiment", "gait", "--truth", "linear", "--duration", "1", "--controllers",
                 "mrac", "--json", *extra])  # fmt: skip
    out, err = capsys.readouterr()
    assert code == 0, err
    return dict(json.loads(out)["results"]["mrac"])


def test_rates_for_both_joints_equal_the_same_rates_per_joint(
    capsys: pytest.CaptureFixture[str],
) -> None:
    both = _gait(capsys, "--rates", "K=0.5,Lambda=0.25")
    per_joint = _gait(capsys, "--rates", "hip:K=0.5,Lambda=0.25;knee:Lambda=0.25,K=0.5")
    default = _gait(capsys)
    assert both == per_joint
    assert both != default  # the rates reached the law (the defaults are 1, 1)


def test_the_families_named_for_the_command_line_are_the_walks_families() -> None:
    # Two tables written apart (the CLI's, importable without numpy, and the walk's): the
    # same families, each with as many gain names as its paper's initial gains per joint.
    from imrac._choices import FAMILY_GAINS
    from imrac.experiments import PAPER_INITIAL_GAINS

    assert set(FAMILY_GAINS) == set(PAPER_INITIAL_GAINS)
    for family, names in FAMILY_GAINS.items():
        for joint, gains in PAPER_INITIAL_GAINS[family].items():
            assert len(gains) == len(names), (family, joint)
