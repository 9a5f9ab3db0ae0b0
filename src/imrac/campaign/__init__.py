"""Robustness campaigns: Monte Carlo over perturbed plants, chunked, on a process pool or Dask."""

from . import _core, _run
from ._core import *  # noqa: F403
from ._run import *  # noqa: F403

__all__ = [*_core.__all__, *_run.__all__]
