"""Bad input to every ``imrac`` sub-command: one line, exit status 2, nothing written.

The project standard (issue #15): bad input gets one short line on stderr starting
``imrac: error:`` and exit status 2, before any computation, file or motor command; never a
traceback or a numpy warning, never a file created or half-written.  Each case below runs
``imrac.cli.main`` in process, in a fresh empty working directory, and checks all of that,
plus that the shared fixture files and the design cache are untouched.

Cases marked ``runtime owner`` fail today in commands whose code is maintained separately
(``run``, ``virtual-device``, ``relay``, ``sessions``, ``export``, ``serve``, ``user``); the
mark is strict so it must be removed once they pass.
"""

from __future__ import annotations

import os
import signal
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from types import FrameType
from typing import Any

import pytest

from imrac import cli

# A case still running after this long has started real work: fail it, do not hang.
CASE_TIMEOUT_S = 20

RUNTIME = pytest.mark.xfail(reason="runtime owner", strict=True)

BIG = "1" + "0" * 400  # a 401-digit number: float() gives inf; the error line must stay short
STEP = ["step", "--plant", "amiri2023:hip", "--controller", "pd", "--gains", "K=1,Lambda=1"]
TUNE = ["tune", "--plant", "amiri2023:hip", "--method", "pso"]
GAIT = ["experiment", "gait", "--controllers", "pd", "--duration", "1"]
EXCITE = ["excite", "--duration", "1", "--out", "x.csv"]
IDENT = ["identify", "--data", "{ident}"]
RUN = ["run", "--device", "virtual", "--controller", "pd", "--duration", "0.05"]
CAMPAIGN = ["campaign", "--controllers", "mrac", "--n-plants", "2", "--duration", "1", "--quiet"]


def case(cid: str, *argv: str, runtime: bool = False) -> Any:
    """One table row: an id and the command line (``{name}`` names a fixture file)."""
    return pytest.param(list(argv), id=cid, marks=[RUNTIME] if runtime else [])


# fmt: off
CASES = [
    # -- top level / plants --------------------------------------------------------------
    case("no-command"),
    case("unknown-command", "nosuch"),
    case("plants-unknown-flag", "plants", "--bogus"),
    case("plants-extra-arg", "plants", "extra"),
    # -- step ----------------------------------------------------------------------------
    case("step-missing-plant", "step", "--controller", "pd", "--gains", "K=1,Lambda=1"),
    case("step-unknown-flag", *STEP, "--bogus", "1"),
    case("step-plant-nan", *STEP, "--plant", "nan,1,1,1,1"),
    case("step-plant-inf", *STEP, "--plant", "inf,1,1,1,1"),
    case("step-plant-minus-inf", *STEP, "--plant", "1,1,-inf,1,1"),
    case("step-plant-zero", *STEP, "--plant", "1,0,1,1,1"),
    case("step-plant-negative", *STEP, "--plant", "1,1,1,-1,1"),
    case("step-plant-1e308-b", *STEP, "--plant", "1e308,1,1,1,1"),
    case("step-plant-1e308-a1", *STEP, "--plant", "1,1e308,1,1,1"),
    case("step-plant-1e308-a4", *STEP, "--plant", "1,1,1,1,1e308"),
    case("step-plant-tiny-a1", *STEP, "--plant", "1,1e-308,1,1,1"),
    case("step-plant-400-digits", *STEP, "--plant", f"{BIG},1,1,1,1"),
    case("step-plant-empty", *STEP, "--plant", ""),
    case("step-plant-unicode", *STEP, "--plant", "é☃\U0001f600"),
    case("step-plant-long-junk", *STEP, "--plant", "x" * 5000),
    case("step-plant-file-missing", *STEP, "--plant", "file:{missing}"),
    case("step-plant-file-dir", *STEP, "--plant", "file:{dir}"),
    case("step-plant-file-empty", *STEP, "--plant", "file:{empty}"),
    case("step-plant-file-binary", *STEP, "--plant", "file:{binary}"),
    case("step-plant-file-nested", *STEP, "--plant", "file:{nested}"),
    case("step-plant-file-non-utf8", *STEP, "--plant", "file:{nonutf8}"),
    case("step-plant-file-huge", *STEP, "--plant", "file:{sparse}"),
    case("step-plant-file-dev-zero", *STEP, "--plant", "file:/dev/zero"),
    case("step-plant-file-string-coeff", *STEP, "--plant", "file:{strmodel}"),
    case("step-gains-1e308-K", *STEP, "--gains", "K=1e308,Lambda=1"),
    case("step-gains-1e308-Lambda", *STEP, "--gains", "K=1,Lambda=1e308"),
    case("step-gains-pid-1e308", *STEP, "--controller", "pid", "--gains", "Kp=1e308,Ki=1,Kd=1"),
    case("step-gains-nan", *STEP, "--gains", "K=nan,Lambda=1"),
    case("step-gains-inf", *STEP, "--gains", "K=inf,Lambda=1"),
    case("step-gains-400-digits", *STEP, "--gains", f"K={BIG},Lambda=1"),
    case("step-gains-empty", *STEP, "--gains", ""),
    case("step-gains-unicode", *STEP, "--gains", "K=☃,Lambda=1"),
    case("step-t-end-nan", *STEP, "--t-end", "nan"),
    case("step-t-end-inf", *STEP, "--t-end", "inf"),
    case("step-t-end-zero", *STEP, "--t-end", "0"),
    case("step-t-end-negative", *STEP, "--t-end", "-1"),
    case("step-t-end-1e308", *STEP, "--t-end", "1e308"),
    case("step-dt-tiny", *STEP, "--dt", "1e-308"),
    case("step-dt-wrong-type", *STEP, "--dt", "fast"),
    case("step-pwm-bits-wrong-type", *STEP, "--sampled", "--pwm-bits", "1.5"),
    case("step-encoder-cpr-huge", *STEP, "--sampled", "--encoder-cpr", "99999999999999999999"),
    case("step-noise-1e308", *STEP, "--sampled", "--noise-std-rad", "1e308"),
    case("step-noise-negative", *STEP, "--sampled", "--noise-std-rad", "-1"),
    case("step-seed-huge", *STEP, "--sampled", "--noise-std-rad", "0.01", "--seed", BIG),
    case("step-seed-unused", *STEP, "--seed", "3"),
    case("step-v-max-unused", *STEP, "--sampled", "--no-saturation", "--v-max", "24"),
    case("step-pwm-bits-unused", *STEP, "--sampled", "--no-saturation", "--pwm-bits", "10"),
    case("step-plot-proc", *STEP, "--plot", "/proc/x.png"),
    case("step-plot-missing-folder", *STEP, "--plot", "nodir/x.png"),
    case("step-plot-directory", *STEP, "--plot", "{dirpng}"),
    case("step-plot-not-png", *STEP, "--plot", "x.txt"),
    # -- tune ----------------------------------------------------------------------------
    case("tune-missing-method", "tune", "--plant", "amiri2023:hip"),
    case("tune-bounds-1e308", *TUNE, "--bounds", "K=0:1e308,Lambda=0:1"),
    case("tune-bounds-minus-1e308", *TUNE, "--bounds", "K=-1e308:0,Lambda=0:1"),
    case("tune-bounds-nan", *TUNE, "--bounds", "K=0:nan,Lambda=0:1"),
    case("tune-bounds-400-digits", *TUNE, "--bounds", f"K=0:{BIG},Lambda=0:1"),
    case("tune-plant-1e308", "tune", "--plant", "1e308,1,1,1,1", "--method", "zn"),
    case("tune-plant-1e308-relay", "tune", "--plant", "1e308,1,1,1,1", "--method", "relay"),
    case("tune-plant-1e308-a1", "tune", "--plant", "1,1e308,1,1,1", "--method", "zn"),
    case("tune-population-1e8", *TUNE, "--population", "100000000"),
    case("tune-iterations-1e8", *TUNE, "--iterations", "100000000"),
    case("tune-ga-population-1e8", *TUNE, "--method", "ga", "--population", "100000000"),
    case("tune-de-iterations-1e8", *TUNE, "--method", "de", "--iterations", "100000000"),
    case("tune-budget", *TUNE, "--population", "5000", "--iterations", "5000"),
    case("tune-population-zero", *TUNE, "--population", "0"),
    case("tune-population-wrong-type", *TUNE, "--population", "many"),
    case("tune-seed-unused", "tune", "--plant", "amiri2023:hip", "--method", "zn", "--seed", "1"),
    case("tune-t-end-nan", *TUNE, "--t-end", "nan"),
    case("tune-plot-proc", *TUNE, "--plot", "/proc/x.png"),
    case("tune-plant-file-nested", "tune", "--plant", "file:{nested}", "--method", "zn"),
    # -- reproduce -----------------------------------------------------------------------
    case("reproduce-missing-paper", "reproduce", "--out", "r"),
    case("reproduce-out-proc", "reproduce", "--paper", "2019", "--out", "/proc/x"),
    case("reproduce-out-file", "reproduce", "--paper", "2019", "--out", "{empty}"),
    case("reproduce-out-empty", "reproduce", "--paper", "2019", "--out", ""),
    case("reproduce-seed-negative", "reproduce", "--paper", "2019", "--out", "r", "--seed", "-1"),
    # -- design --------------------------------------------------------------------------
    case("design-rate-nan", "design", "--rate", "nan"),
    case("design-rate-zero", "design", "--rate", "0"),
    case("design-rate-1e308", "design", "--rate", "1e308"),
    case("design-amplitude-inf", "design", "--amplitude", "inf"),
    case("design-seed-negative", "design", "--seed", "-1"),
    case("design-encoder-negative", "design", "--encoder-cpr", "-1"),
    case("design-out-proc", "design", "--out", "/proc/x.json"),
    case("design-out-directory", "design", "--out", "{dir}"),
    case("design-out-missing-folder", "design", "--out", "nodir/c.json"),
    case("design-plot-proc", "design", "--plot", "/proc/x.png"),
    case("design-hip-model-nested", "design", "--hip-model", "file:{nested}"),
    case("design-hip-model-1e308", "design", "--hip-model", "1e308,1,1,1,1"),
    case("design-unknown-flag", "design", "--gains", "K=1"),
    # -- experiment gait -----------------------------------------------------------------
    case("gait-missing-kind", "experiment"),
    case("gait-duration-nan", *GAIT, "--duration", "nan"),
    case("gait-duration-inf", *GAIT, "--duration", "inf"),
    case("gait-duration-zero", *GAIT, "--duration", "0"),
    case("gait-duration-negative", *GAIT, "--duration", "-1"),
    case("gait-amplitude-nan", *GAIT, "--amplitude", "nan"),
    case("gait-amplitude-1e308", *GAIT, "--amplitude", "1e308"),
    case("gait-seed-negative", *GAIT, "--seed", "-1"),
    case("gait-trajectory-missing", *GAIT, "--trajectory-csv", "{missing}"),
    case("gait-trajectory-dir", *GAIT, "--trajectory-csv", "{dir}"),
    case("gait-trajectory-empty", *GAIT, "--trajectory-csv", "{empty}"),
    case("gait-trajectory-binary", *GAIT, "--trajectory-csv", "{binary}"),
    case("gait-trajectory-huge", *GAIT, "--trajectory-csv", "{sparse}"),
    case("gait-trajectory-dev-zero", *GAIT, "--trajectory-csv", "/dev/zero"),
    case("gait-out-proc", *GAIT, "--out", "/proc/x"),
    case("gait-out-file", *GAIT, "--out", "{empty}"),
    case("gait-rates-unused", *GAIT, "--rates", "K=1,Lambda=1"),
    case("gait-rates-empty", "experiment", "gait", "--controllers", "mrac", "--duration", "1",
         "--rates", ""),
    case("gait-reference-model-empty", "experiment", "gait", "--controllers", "mrac",
         "--duration", "1", "--reference-model", ""),
    case("gait-robust-unused", *GAIT, "--controllers", "pid", "--robust"),
    case("gait-reference-model-unused", *GAIT, "--controllers", "pid", "--reference-model", "2019"),
    case("gait-controller-file-unused", *GAIT, "--controllers", "mrac", "--controller-file", "c"),
    case("gait-controller-file-nested", *GAIT, "--controller-file", "{nested}"),
    case("gait-controller-file-empty", *GAIT, "--controller-file", "{empty}"),
    case("gait-controller-file-binary", *GAIT, "--controller-file", "{binary}"),
    case("gait-hip-model-1e308", *GAIT, "--hip-model", "1e308,1,1,1,1"),
    case("gait-unknown-flag", *GAIT, "--gains", "K=1,Lambda=1"),
    # -- identify ------------------------------------------------------------------------
    case("identify-missing-data", "identify"),
    case("identify-data-missing", "identify", "--data", "{missing}"),
    case("identify-data-dir", "identify", "--data", "{dir}"),
    case("identify-data-empty", "identify", "--data", "{empty}"),
    case("identify-data-binary", "identify", "--data", "{binary}"),
    case("identify-data-non-utf8", "identify", "--data", "{nonutf8}"),
    case("identify-data-huge", "identify", "--data", "{sparse}"),
    case("identify-data-dev-zero", "identify", "--data", "/dev/zero"),
    case("identify-validate-nan", *IDENT, "--validate", "nan"),
    case("identify-validate-negative", *IDENT, "--validate", "-0.1"),
    case("identify-order-zero", *IDENT, "--order", "0"),
    case("identify-order-wrong-type", *IDENT, "--order", "three"),
    case("identify-fix-a1-nan", *IDENT, "--fix-a1", "nan"),
    case("identify-fix-a1-negative", *IDENT, "--fix-a1", "-1"),
    case("identify-fix-a1-zero", *IDENT, "--fix-a1", "0"),
    case("identify-fix-a1-400-digits", *IDENT, "--fix-a1", BIG),
    case("identify-seed-unused", *IDENT, "--seed", "1"),
    case("identify-joint-unused", *IDENT, "--joint", "left_knee"),
    case("identify-session-negative", *IDENT, "--session", "-1"),
    case("identify-session-huge", *IDENT, "--session", BIG),
    case("identify-plot-proc", *IDENT, "--plot", "/proc/x.png"),
    case("identify-save-directory", *IDENT, "--save", "{dirjson}"),
    case("identify-save-missing-folder", *IDENT, "--save", "nodir/m.json"),
    # -- excite (fails before the device is opened) --------------------------------------
    case("excite-knee-hold-nan", *EXCITE, "--knee-hold-deg", "nan"),
    case("excite-knee-hold-inf", *EXCITE, "--knee-hold-deg", "inf"),
    case("excite-knee-hold-1e308", *EXCITE, "--knee-hold-deg", "1e308"),
    case("excite-knee-hold-negative", *EXCITE, "--knee-hold-deg", "-5"),
    case("excite-duration-nan", *EXCITE, "--duration", "nan"),
    case("excite-duration-zero", *EXCITE, "--duration", "0"),
    case("excite-duration-1e308", *EXCITE, "--duration", "1e308"),
    case("excite-rate-nan", *EXCITE, "--rate", "nan"),
    case("excite-rate-1e308", *EXCITE, "--rate", "1e308"),
    case("excite-rate-negative", *EXCITE, "--rate", "-1"),
    case("excite-amplitude-1e308", *EXCITE, "--amplitude-v", "1e308"),
    case("excite-amplitude-zero", *EXCITE, "--amplitude-v", "0"),
    case("excite-offset-nan", *EXCITE, "--offset-v", "nan"),
    case("excite-offset-inf", *EXCITE, "--offset-v", "-inf"),
    case("excite-bit-1e308", *EXCITE, "--bit-ms", "1e308"),
    case("excite-bit-unused", *EXCITE, "--signal", "chirp", "--bit-ms", "50"),
    case("excite-seed-negative", *EXCITE, "--seed", "-1"),
    case("excite-joint-unicode", *EXCITE, "--joint", "☃"),
    case("excite-device-empty", *EXCITE, "--device", ""),
    case("excite-no-output", "excite", "--duration", "1"),
    case("excite-out-proc", "excite", "--duration", "1", "--out", "/proc/x.csv"),
    case("excite-out-missing-folder", "excite", "--duration", "1", "--out", "nodir/x.csv"),
    case("excite-out-directory", "excite", "--duration", "1", "--out", "{dircsv}"),
    case("excite-record-proc", "excite", "--duration", "1", "--record", "/proc/x.db"),
    case("excite-record-missing-folder", "excite", "--duration", "1", "--record", "no/x.db"),
    case("excite-record-directory", "excite", "--duration", "1", "--record", "{dir}"),
    # -- campaign ------------------------------------------------------------------------
    case("campaign-n-plants-zero", *CAMPAIGN, "--n-plants", "0"),
    case("campaign-n-plants-wrong-type", *CAMPAIGN, "--n-plants", "1e308"),
    case("campaign-perturb-nan", *CAMPAIGN, "--perturb", "nan"),
    case("campaign-perturb-one", *CAMPAIGN, "--perturb", "1"),
    case("campaign-duration-zero", *CAMPAIGN, "--duration", "0"),
    case("campaign-chunk-zero", *CAMPAIGN, "--chunk", "0"),
    case("campaign-chunk-huge", *CAMPAIGN, "--chunk", "1000000000"),
    case("campaign-noise-1e308", *CAMPAIGN, "--noise-std-rad", "1e308"),
    case("campaign-delay-huge", *CAMPAIGN, "--delay-samples", "1000000000"),
    case("campaign-seed-negative", *CAMPAIGN, "--seed", "-1"),
    case("campaign-executor-bogus", *CAMPAIGN, "--executor", "cloud"),
    case("campaign-dask-unreachable", *CAMPAIGN, "--executor", "dask://127.0.0.1:9", "--out", "c"),
    case("campaign-out-proc", *CAMPAIGN, "--out", "/proc/x"),
    case("campaign-out-file", *CAMPAIGN, "--out", "{empty}"),
    case("campaign-resume-no-out", *CAMPAIGN, "--resume"),
    case("campaign-controller-file-unused", *CAMPAIGN, "--controller-file", "{empty}"),
    case("campaign-robust-unused", *CAMPAIGN, "--controllers", "pid", "--robust"),
    case("campaign-plant-unicode", *CAMPAIGN, "--plant", "☃"),
    # -- demo ----------------------------------------------------------------------------
    case("demo-out-proc", "demo", "--out", "/proc/x"),
    case("demo-out-file", "demo", "--out", "{empty}"),
    case("demo-unknown-flag", "demo", "--bogus"),
    # -- run (runtime owner) -------------------------------------------------------------
    case("run-missing-device", "run", "--controller", "pd"),
    case("run-rate-nan", *RUN, "--rate", "nan"),
    case("run-duration-negative", *RUN, "--duration", "-1"),
    case("run-duration-inf", *RUN, "--duration", "inf"),
    case("run-max-speed-1e308", *RUN, "--max-speed", "1e308"),
    case("run-link-timeout-1e308", *RUN, "--link-timeout-ms", "1e308"),
    case("run-patient-id-huge", *RUN, "--patient-id", BIG),
    case("run-trajectory-missing", *RUN, "--trajectory", "{missing}"),
    case("run-trajectory-empty", *RUN, "--trajectory", "{empty}"),
    case("run-trajectory-binary", *RUN, "--trajectory", "{binary}"),
    case("run-trajectory-huge", *RUN, "--trajectory", "{sparse}"),
    case("run-gains-unused", *RUN, "--gains", "K=1,Lambda=1"),
    case("run-gains-empty", *RUN[:4], "imrac-paper", "--duration", "0.1", "--gains", ""),
    case("run-hip-model-1e308", *RUN, "--hip-model", "1e308,1,1,1,1"),
    case("run-hip-model-nested", *RUN, "--hip-model", "file:{nested}"),
    case("run-controller-file-nested", *RUN, "--controller-file", "{nested}"),
    case("run-record-proc", *RUN, "--record", "/proc/x.db"),
    case("run-record-directory", *RUN, "--record", "{dir}"),
    # -- virtual-device, relay (runtime owner) -------------------------------------------
    case("vdev-watchdog-nan", "virtual-device", "--pty", "--watchdog-ms", "nan"),
    case("vdev-corrupt-two", "virtual-device", "--pty", "--corrupt", "2"),
    case("vdev-drop-negative", "virtual-device", "--pty", "--drop", "-1"),
    case("vdev-delay-inf", "virtual-device", "--pty", "--delay-ms", "inf"),
    case("vdev-unknown-flag", "virtual-device", "--bogus"),
    case("relay-missing-serial", "relay", "--listen", "127.0.0.1:0"),
    case("relay-listen-junk", "relay", "--serial", "/dev/null", "--listen", "☃"),
    case("relay-timeout-nan", "relay", "--serial", "{missing}", "--listen", "127.0.0.1:0",
         "--pc-timeout-ms", "nan"),
    # -- sessions, export (runtime owner) ------------------------------------------------
    case("sessions-missing-db-flag", "sessions"),
    case("sessions-db-missing", "sessions", "--db", "{missing}"),
    case("sessions-db-empty-file", "sessions", "--db", "{empty}"),
    case("sessions-db-binary", "sessions", "--db", "{binary}"),
    case("sessions-db-directory", "sessions", "--db", "{dir}"),
    case("export-session-wrong-type", "export", "--db", "{missing}", "--session", "one",
         "--out", "x.csv"),
    case("export-db-binary", "export", "--db", "{binary}", "--session", "1", "--out", "x.csv"),
    case("export-out-proc", "export", "--db", "{missing}", "--session", "1", "--out",
         "/proc/x.csv"),
    case("export-out-directory", "export", "--db", "{missing}", "--session", "1", "--out",
         "{dircsv}"),
    # -- serve, user add (runtime owner) -------------------------------------------------
    case("serve-db-empty-string", "serve", "--db", ""),
    case("serve-db-proc", "serve", "--db", "/proc/x.db"),
    case("serve-db-binary", "serve", "--db", "{binary}"),
    case("serve-port-negative", "serve", "--port", "-1"),
    case("serve-port-huge", "serve", "--port", "99999"),
    case("user-missing-role", "user", "add", "alice"),
    case("user-db-binary", "user", "add", "alice", "--role", "physiotherapist", "--db",
         "{binary}", "--password-stdin"),
    case("user-db-proc", "user", "add", "alice", "--role", "physiotherapist", "--db",
         "/proc/x.db", "--password-stdin"),
    case("user-patient-id-huge", "user", "add", "bob", "--role", "patient", "--patient-id", BIG,
         "--password-stdin"),
]
# fmt: on


def _tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its size and modification time."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Bad input files, shared by every case (and checked unchanged after each)."""
    d = tmp_path_factory.mktemp("bad-input-fixtures")
    files = {
        "empty": b"",
        "binary": bytes(range(256)) * 16,
        "nested": b"[" * 100_000,
        "nonutf8": b'{"b": "\xff\xfe", "a": [1, 2, 3, 4]}',
        "strmodel": b'{"b": "26.4", "a": [0.001, 0.2362, 1.606, 4.6603]}',
    }
    paths = {}
    for name, data in files.items():
        (d / f"{name}.json").write_bytes(data)
        paths[name] = str(d / f"{name}.json")
    # 200 MB that occupy no disk: a reader that does not cap its read would take seconds.
    with open(d / "sparse.csv", "wb") as fh:
        fh.truncate(200_000_000)
    paths["sparse"] = str(d / "sparse.csv")
    ident = d / "ident.csv"
    ident.write_text(
        "t_s,voltage_v,angle_rad\n"
        + "".join(f"{k * 1e-3:.3f},{(-1) ** (k // 50)},{k * 1e-5}\n" for k in range(400))
    )
    paths["ident"] = str(ident)
    for name in ("dir", "dirpng", "dirjson", "dircsv"):
        suffix = {"dir": "", "dirpng": ".png", "dirjson": ".json", "dircsv": ".csv"}[name]
        (d / f"folder{suffix}").mkdir()
        paths[name] = str(d / f"folder{suffix}")
    paths["missing"] = str(d / "missing.json")
    return paths


class _CaseTimeout(Exception):
    pass


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise _CaseTimeout(f"still running after {CASE_TIMEOUT_S} s: the command started work")


@pytest.fixture
def guard() -> Iterator[None]:
    """Interrupt a case that did not fail fast (it would otherwise run a loop or a server)."""
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_TIMEOUT_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("argv", CASES)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(
    argv: list[str],
    fixtures: dict[str, str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    guard: None,
) -> None:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.chdir(cwd)
    monkeypatch.setenv("IMRAC_CACHE_DIR", str(cache))
    monkeypatch.setattr(sys, "stdin", _NoInput())
    argv = [a.format(**fixtures) if "{" in a else a for a in argv]
    fixture_dir = Path(fixtures["empty"]).parent
    before = _tree(fixture_dir)
    with warnings.catch_warnings():
        # A numpy RuntimeWarning on the way to the error is a bug, whatever pytest's -W says.
        warnings.simplefilter("error")
        code = cli.main(argv)
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err[-2000:])
    assert len(lines) == 1, err[-2000:]
    line = lines[0]
    assert line.startswith("imrac: error: "), line
    assert len(line) < 300, line
    assert "Traceback" not in err and "Warning" not in err, err
    assert out == "", out[:500]
    assert _tree(cwd) == {}, "a file was created in the working directory"
    assert _tree(cache) == {}, "the design cache was written"
    assert _tree(fixture_dir) == before, "an input file was changed"


class _NoInput:
    """A stdin with nothing to read (``user add --password-stdin``, ``getpass``)."""

    def read(self, *_: Any) -> str:
        return ""

    def readline(self, *_: Any) -> str:
        return ""

    def isatty(self) -> bool:
        return False

    def fileno(self) -> int:
        raise OSError("no stdin in this test")


# -- caps that a fixture file cannot reach cheaply: the same code with the limit lowered ----


def test_trajectory_rows_beyond_the_cap_are_refused_without_parsing_the_rest(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from imrac.trajectories import TrajectoryError, _csv, load_trajectory_csv

    monkeypatch.setattr(_csv, "MAX_CSV_ROWS", 100)
    rows = "".join(f"{k * 0.01:.2f},0,0\n" for k in range(101))
    # Row 102 would fail to parse: the cap must stop the reading before it.
    text = "t_s,hip_deg,knee_deg\n" + rows + "not,a,row\n"
    with pytest.raises(TrajectoryError, match="more than 100 rows"):
        load_trajectory_csv(text, dt=0.01)
    load_trajectory_csv("t_s,hip_deg,knee_deg\n" + rows[: rows.index("1.00,")], dt=0.01)


def test_identification_rows_beyond_the_cap_are_refused_while_streaming(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from imrac.identify import IdentificationError, _data, read_identification_csv

    monkeypatch.setattr(_data, "MAX_SAMPLES", 300)
    path = tmp_path / "long.csv"
    body = "".join(f"{k * 1e-3:.3f},{(-1) ** (k // 50)},{k * 1e-5}\n" for k in range(301))
    path.write_text("t_s,voltage_v,angle_rad\n" + body + "bad,row,here\n")
    with pytest.raises(IdentificationError, match="more than 300 samples"):
        read_identification_csv(path)


def test_identification_csv_beyond_the_byte_cap_is_refused_unread(tmp_path: Path) -> None:
    from imrac.identify import MAX_CSV_BYTES, IdentificationError, read_identification_csv

    path = tmp_path / "sparse.csv"
    with open(path, "wb") as fh:
        fh.truncate(MAX_CSV_BYTES + 1)
    with pytest.raises(IdentificationError, match="at most"):
        read_identification_csv(path)


def test_saturated_objective_evaluates_a_big_population_in_chunks(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Memory bounded by the chunk: the sampled loop never sees more candidates at once."""
    import numpy as np

    from imrac.tuning import StepObjective, _objective

    monkeypatch.setattr(_objective, "_SATURATED_CHUNK", 4)
    seen: list[int] = []
    real = getattr(_objective, "simulate_loop")  # noqa: B009 - not re-exported

    def spy(*args: Any, **kw: Any) -> Any:
        seen.append(int(kw["batch"]))
        return real(*args, **kw)

    monkeypatch.setattr(_objective, "simulate_loop", spy)
    f = StepObjective("amiri2023:hip", "pd", t_end=0.2, dt=1e-3, saturate=True)
    x = np.array([[1.6 + 0.1 * i, 2.2] for i in range(10)])
    v = f(x)
    assert seen == [4, 4, 2] and f.evaluations == 10
    # Reference: each candidate on its own (a batch of one is never chunked).
    alone = [float(f(x[i : i + 1])[0]) for i in range(10)]
    np.testing.assert_allclose(v, alone, rtol=1e-9)


def test_campaign_dask_error_leaves_no_manifest(tmp_path: Path) -> None:
    """An unreachable scheduler is found before ``--out`` gets its manifest."""
    from imrac.campaign import CampaignError, CampaignSpec, run_campaign

    spec = CampaignSpec(n_plants=2, controllers=("mrac",), duration_s=1.0)
    out = tmp_path / "c"
    with pytest.raises(CampaignError):
        run_campaign(spec, executor="dask://127.0.0.1:9", out=out)
    assert not out.exists()
