"""Start-up (issue #17): ``import imrac`` and the argument parser load no numerics; the
curated namespace is lazy but complete; numba's stale-cache purge still runs before a kernel.

The times themselves are measured by ``benchmarks/bench_cli_startup.py``, not here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import imrac

SRC = Path(imrac.__file__).resolve().parent
HEAVY = ("numpy", "scipy", "numba", "fastapi", "sqlalchemy", "pyarrow", "uvicorn", "serial")


def _loaded_after(code: str) -> list[str]:
    """Top-level packages imported by ``code`` in a fresh interpreter."""
    probe = f"import sys\n{code}\nimport json; print(json.dumps(sorted(sys.modules)))"
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                       env={**os.environ}, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    mods = json.loads(r.stdout.splitlines()[-1])
    return sorted({m.split(".")[0] for m in mods} & set(HEAVY))


@pytest.mark.parametrize(
    "code",
    [
        "import imrac",
        "import imrac.hw.relay, imrac.hw.transport, imrac.hw.spec, imrac.hw.protocol",
        "from imrac.cli import build_parser; build_parser()",
        "from imrac.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
    ],
    ids=["import-imrac", "relay-modules", "build-parser", "help"],
)
def test_no_numerics_before_a_command_needs_them(code: str) -> None:
    assert _loaded_after(code) == []


def test_a_command_still_loads_what_it_runs() -> None:
    loaded = _loaded_after("import imrac\nimrac.step_response")
    assert "numpy" in loaded and "numba" in loaded


def test_the_lazy_namespace_is_the_curated_one() -> None:
    assert {"tune", "run_gait_experiment", "step_response", "PD"} <= set(imrac.__all__)
    assert set(imrac.__all__) <= set(dir(imrac))
    for name in imrac.__all__:
        assert getattr(imrac, name) is not None
    assert imrac.tune is __import__("imrac.tuning", fromlist=["tune"]).tune
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = imrac.nope  # type: ignore[attr-defined]


def test_every_kernel_takes_njit_after_the_cache_purge() -> None:
    # imrac._numba runs _jitcache.purge_stale_caches() before importing numba's njit; a kernel
    # importing numba directly could load a stale cache before the purge ran.
    direct = [
        str(p.relative_to(SRC))
        for p in SRC.rglob("*.py")
        if p.name not in ("_numba.py", "_jitcache.py")
        and any(
            line.lstrip().startswith(("from numba", "import numba"))
            for line in p.read_text(encoding="utf-8").splitlines()
        )
    ]
    assert direct == []
    loaded = _loaded_after("import imrac.control._kernels\nassert sys.modules['imrac._jitcache']")
    assert "numba" in loaded
