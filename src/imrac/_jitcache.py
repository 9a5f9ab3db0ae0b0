"""Keep numba's on-disk cache honest across edits and upgrades of the kernels.

numba (``cache=True``) stamps a cached function with the contents of *its own* source file
only.  Our loops (``sim/_compiled.py``, ``sim/_stats.py``) compile the controller kernels
(``control/_kernels.py``) into their machine code, so editing or upgrading the kernels without
touching the loops' files left the old kernels running from the cache — silently wrong
results, seen once as an order-dependent test failure.  Before the first kernel module is
imported (:mod:`imrac._numba`, where every kernel takes ``njit``), :func:`purge_stale_caches`
hashes every module of the package that uses numba and compares the digest with a stamp kept
*per cache location*; where it differs, that location's imrac cache files (``*.nbi``/``*.nbc``)
are deleted so numba compiles afresh, and the stamp is renewed.  The cost is one read of those
sources per process (a few ms).

Locations, as numba chooses them: the source tree's ``__pycache__`` directories (the default:
development checkouts, writable installs), ``NUMBA_CACHE_DIR`` when set, and numba's per-user
cache directory (used for read-only installs).  A location whose stamp cannot be written is left
alone rather than purged on every import.

Known limit: a process that imported the *old* kernels before an edit (a long-running server)
and compiles a new signature afterwards still writes old code into the cache under the new
stamp; restart such processes after editing a kernel.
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


def _locations(root: Path) -> list[tuple[Path, list[Path], bool]]:
    """``(stamp file, cache directories, create)`` for every place numba may keep imrac's
    caches; ``create``: make the stamp's directory if missing (not numba's per-user one)."""
    source_dirs = sorted({p.parent for p in root.rglob("*.py")})
    out = [(root / "__pycache__" / STAMP_NAME, [d / "__pycache__" for d in source_dirs], True)]
    try:
        from numba.core import config
        from numba.core.caching import UserProvidedCacheLocator
        from numba.misc.appdirs import AppDirs
    except ImportError:  # pragma: no cover - numba is a dependency; its internals may move
        return out
    tag = hashlib.sha1(str(root).encode()).hexdigest()[:16]
    bases = [(str(getattr(config, "CACHE_DIR", "") or ""), True)]
    user_dir = AppDirs(appname="numba", appauthor=False).user_cache_dir  # type: ignore[no-untyped-call]
    bases.append((str(user_dir), False))
    for base, create in bases:
        if not base:
            continue
        dirs = []
        for d in source_dirs:
            # numba's own naming of a source directory's cache (a hash of the path).
            name = UserProvidedCacheLocator.get_suitable_cache_subpath(  # type: ignore[no-untyped-call]
                str(d / "x.py")
            )
            dirs.append(Path(base) / str(name))
        out.append((Path(base) / f"{STAMP_NAME}.{tag}", dirs, create))
    return out


def _read_stamp(stamp: Path) -> str | None:
    try:
        return stamp.read_text(encoding="ascii").strip()
    except (OSError, UnicodeError):  # missing or corrupt: as good as stale
        return None


def _cache_files(dirs: list[Path]) -> list[Path]:
    return [f for d in dirs if d.is_dir() for f in (*d.glob("*.nbi"), *d.glob("*.nbc"))]


def purge_stale_caches(root: Path | None = None) -> bool:
    """Delete imrac's numba cache files wherever they are older than the numba sources.

    Parameters
    ----------
    root : Path, optional
        Package directory (default: the installed ``imrac`` package, by the same absolute
        path numba uses — symlinks are not resolved).

    Returns
    -------
    bool
        True if any location was purged.
    """
    root = Path(os.path.abspath(__file__)).parent if root is None else Path(os.path.abspath(root))
    try:
        digest = _sources_digest(root)
    except OSError:
        return False
    purged = False
    for stamp, dirs, create in _locations(root):
        try:
            if _read_stamp(stamp) == digest:
                continue
            files = _cache_files(dirs)
            if not files and not (create or stamp.parent.is_dir()):
                continue  # nothing cached there, and not our place to create
            stamp.parent.mkdir(parents=True, exist_ok=True)
            # The stamp is written first (to a temporary name): a location we cannot stamp is
            # not purged, or it would be purged again by every import.
            tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}.tmp")
            tmp.write_text(digest + "\n", encoding="ascii")
            for f in files:
                f.unlink(missing_ok=True)
            os.replace(tmp, stamp)  # atomic: a concurrent process sees the old or the new one
            purged = purged or bool(files)
        except OSError:
            continue
    return purged
