"""Keep numba's on-disk cache honest across edits and upgrades of the kernels.

numba (``cache=True``) stamps a cached function with the contents of *its own* source file
only.  Our loops (``sim/_compiled.py``, ``sim/_stats.py``) compile the controller kernels
(``control/_kernels.py``) into their machine code, so editing or upgrading the kernels without
touching the loops' files left the old kernels running from the cache — silently wrong
results, seen once as an order-dependent test failure.  On import, :func:`purge_stale_caches`
hashes every module of the package that uses numba; when the digest differs from the one
recorded beside the cache, it deletes the package's cache files (``*.nbi``/``*.nbc``) so numba
compiles afresh.  The cost is one read of those sources per process (a few ms).

Covered: caches in the source tree's ``__pycache__`` (numba's default, development checkouts
and writable installs) and under ``NUMBA_CACHE_DIR`` when set.  A read-only install makes
numba use its per-user cache directory, which this does not clean (reinstall with
``NUMBA_CACHE_DIR`` set, or clear ``~/.cache/numba``).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["purge_stale_caches"]

STAMP_NAME = "imrac-numba-sources.sha256"


def _sources_digest(root: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        data = path.read_bytes()
        if b"numba" in data:
            h.update(path.relative_to(root).as_posix().encode() + b"\0")
            h.update(data)
    return h.hexdigest()


def _cache_dirs(root: Path) -> list[Path]:
    dirs = [p for p in root.rglob("__pycache__") if p.is_dir()]
    try:
        from numba.core import config
        from numba.core.caching import UserProvidedCacheLocator
    except ImportError:  # pragma: no cover - numba is a dependency
        return dirs
    cache_dir = str(getattr(config, "CACHE_DIR", "") or "")
    if cache_dir:
        for sub in {p.parent for p in root.rglob("*.py")}:
            # numba's own naming of a source directory's cache (a hash of the path).
            name = UserProvidedCacheLocator.get_suitable_cache_subpath(  # type: ignore[no-untyped-call]
                str(sub / "x.py")
            )
            dirs.append(Path(cache_dir) / str(name))
    return dirs


def purge_stale_caches(root: Path | None = None) -> bool:
    """Delete the numba cache files under ``root`` if its numba sources changed since.

    Parameters
    ----------
    root : Path, optional
        Package directory (default: the installed ``imrac`` package).

    Returns
    -------
    bool
        True if the caches were purged (sources new or changed), False if they were current or
        the directory cannot be written.
    """
    root = Path(__file__).resolve().parent if root is None else root
    stamp = root / "__pycache__" / STAMP_NAME
    try:
        digest = _sources_digest(root)
        if stamp.is_file() and stamp.read_text().strip() == digest:
            return False
        for d in _cache_dirs(root):
            for f in list(d.glob("*.nbi")) + list(d.glob("*.nbc")):
                f.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP_NAME}.{os.getpid()}.tmp")
        tmp.write_text(digest + "\n")
        os.replace(tmp, stamp)  # atomic: a concurrent process reads the old or the new stamp
    except OSError:
        return False
    return True
