"""The papers' experiments on the virtual exoskeleton, the controller specification, its
design for the loop that runs and the session plan (orchestration of the numerics, no I/O)."""

from . import _design, _gait, _plan, _spec
from ._design import *  # noqa: F403
from ._gait import *  # noqa: F403
from ._plan import *  # noqa: F403
from ._spec import *  # noqa: F403

__all__ = [*_design.__all__, *_gait.__all__, *_plan.__all__, *_spec.__all__]
