"""Controllers with an explicit-state ``step``, shared by the simulator and the real-time loop."""

from . import _factory, _joints, _pid
from ._factory import *  # noqa: F403
from ._joints import *  # noqa: F403
from ._pid import *  # noqa: F403

__all__ = [*_factory.__all__, *_joints.__all__, *_pid.__all__]
