"""The one simulation engine: exact continuous closed loop (view a) and sampled loop (view b)."""

from . import _closed_loop, _open_loop, _sampled, _stats, _step
from ._closed_loop import *  # noqa: F403
from ._open_loop import *  # noqa: F403
from ._sampled import *  # noqa: F403
from ._stats import *  # noqa: F403
from ._step import *  # noqa: F403

__all__ = [
    *_closed_loop.__all__,
    *_open_loop.__all__,
    *_sampled.__all__,
    *_stats.__all__,
    *_step.__all__,
]
