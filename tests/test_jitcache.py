"""numba's cache and cross-module kernels: the stale-cache hazard and :mod:`imrac._jitcache`."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from imrac._jitcache import STAMP_NAME, purge_stale_caches

KERNEL = """
from numba import njit

@njit(cache=True)
def value():
    return {v}
"""

LOOP = """
from numba import njit
from .kernel import value

@njit(cache=True)
def loop():
    return value()
"""


def _package(tmp_path: Path, purge: bool) -> Path:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    init = ""
    if purge:
        init = "from pathlib import Path\nfrom imrac._jitcache import purge_stale_caches\n"
        init += "purge_stale_caches(Path(__file__).parent)\n"
    (pkg / "__init__.py").write_text(init)
    (pkg / "kernel.py").write_text(KERNEL.format(v=1))
    (pkg / "loop.py").write_text(textwrap.dedent(LOOP))
    return pkg


def _cached_package(tmp_path: Path, ext: str) -> tuple[Path, Path, Path]:
    """The package with a (fake) numba cache file in its ``__pycache__``."""
    pkg = _package(tmp_path, purge=False)
    cache = pkg / "__pycache__"
    cache.mkdir()
    fake = cache / f"loop.loop-7.py312.{ext}"
    fake.write_bytes(b"x")
    return pkg, cache, fake


def _run(tmp_path: Path, env: dict[str, str]) -> int:
    out = subprocess.run(
        [sys.executable, "-c", "from pkg.loop import loop; print(loop())"],
        cwd=tmp_path, capture_output=True, text=True, check=True, env={**os.environ, **env},
    )  # fmt: skip
    return int(out.stdout.strip())


@pytest.mark.parametrize("where", ["in-tree", "NUMBA_CACHE_DIR"])
@pytest.mark.parametrize("purge", [False, True], ids=["numba-alone", "with-purge"])
def test_edit_of_a_kernel_reaches_the_cached_caller(
    tmp_path: Path, purge: bool, where: str
) -> None:
    pkg = _package(tmp_path, purge)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")} if where != "in-tree" else {}
    env.setdefault("NUMBA_CACHE_DIR", "")
    assert _run(tmp_path, env) == 1
    cached = list((tmp_path / "numba-cache").rglob("*.nbi")) + list(pkg.rglob("*.nbi"))
    assert cached, "the first run left no cache"
    (pkg / "kernel.py").write_text(KERNEL.format(v=2))
    # numba alone keeps the caller's stale machine code (the reason for the purge); if numba
    # ever tracks cross-module dependencies, the first case fails and the purge can go.
    assert _run(tmp_path, env) == (2 if purge else 1)


def test_purge_only_when_the_numba_sources_change(tmp_path: Path) -> None:
    pkg, cache, fake = _cached_package(tmp_path, "nbi")
    assert purge_stale_caches(pkg) is True
    assert not fake.exists()
    assert (cache / STAMP_NAME).is_file()
    fake.write_bytes(b"x")
    assert purge_stale_caches(pkg) is False  # unchanged sources: the cache is kept
    assert fake.exists()
    (pkg / "notes.py").write_text("x = 1\n")  # no numba in it: not a kernel source
    assert purge_stale_caches(pkg) is False
    (pkg / "kernel.py").write_text(KERNEL.format(v=3))
    assert purge_stale_caches(pkg) is True
    assert not fake.exists()


def test_each_cache_location_keeps_its_own_stamp(tmp_path: Path) -> None:
    # Caches under NUMBA_CACHE_DIR=Y, an edit, a run with the in-tree cache (which purges and
    # stamps the tree), then Y again: Y's loops are still stale and must be purged too.
    pkg = _package(tmp_path, purge=True)
    y = {"NUMBA_CACHE_DIR": str(tmp_path / "y")}
    in_tree = {"NUMBA_CACHE_DIR": ""}
    assert _run(tmp_path, y) == 1
    (pkg / "kernel.py").write_text(KERNEL.format(v=2))
    assert _run(tmp_path, in_tree) == 2
    assert _run(tmp_path, y) == 2


def test_a_location_that_cannot_be_stamped_is_not_purged(tmp_path: Path) -> None:
    pkg, cache, fake = _cached_package(tmp_path, "nbi")
    # The stamp's temporary name taken by a directory: writing the stamp fails.
    (cache / f"{STAMP_NAME}.{os.getpid()}.tmp").mkdir()
    assert purge_stale_caches(pkg) is False
    assert fake.exists()


def test_a_corrupt_stamp_is_replaced(tmp_path: Path) -> None:
    pkg, cache, fake = _cached_package(tmp_path, "nbc")
    (cache / STAMP_NAME).write_bytes(b"\xff\xfe not a digest")
    assert purge_stale_caches(pkg) is True
    assert not fake.exists()
    assert purge_stale_caches(pkg) is False
