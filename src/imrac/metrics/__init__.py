"""Step and tracking metrics (pure numerics)."""

from . import _horizons, _json, _running, _step, _tracking
from ._horizons import *  # noqa: F403
from ._json import *  # noqa: F403
from ._running import *  # noqa: F403
from ._step import *  # noqa: F403
from ._tracking import *  # noqa: F403

__all__ = [
    *_horizons.__all__,
    *_json.__all__,
    *_running.__all__,
    *_step.__all__,
    *_tracking.__all__,
]
