"""Joint models: presets, physical parameterisation, nonlinear leg, actuator and sensor chain."""

from . import _batch, _chain, _joint, _leg, _physical
from ._batch import *  # noqa: F403
from ._chain import *  # noqa: F403
from ._joint import *  # noqa: F403
from ._leg import *  # noqa: F403
from ._physical import *  # noqa: F403

__all__ = [*_batch.__all__, *_chain.__all__, *_joint.__all__, *_leg.__all__, *_physical.__all__]
