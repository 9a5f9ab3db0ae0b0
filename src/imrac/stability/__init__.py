"""Closed-loop poles, Routh-Hurwitz, gain and phase margins (pure numerics)."""

from . import _lyapunov, _margins, _poles, _routh
from ._lyapunov import *  # noqa: F403
from ._margins import *  # noqa: F403
from ._poles import *  # noqa: F403
from ._routh import *  # noqa: F403

__all__ = [*_lyapunov.__all__, *_margins.__all__, *_poles.__all__, *_routh.__all__]
