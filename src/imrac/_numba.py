"""``numba.njit`` for imrac's kernels, imported only once their on-disk caches are known fresh.

numba's cache does not see cross-module changes (:mod:`imrac._jitcache`): the stale caches
are purged before the first kernel module is compiled or loaded from the cache.  Every
kernel module takes ``njit`` from here (``from .._numba import njit``), so ``import imrac``
itself neither imports numba nor reads the sources; the purge runs once per process, when a
kernel is first needed.
"""

from ._jitcache import purge_stale_caches

purge_stale_caches()

from numba import njit  # noqa: E402

__all__ = ["njit"]
