"""Controller tuning: Ziegler-Nichols (search and relay), GA, PSO and differential evolution."""

from . import _objective, _optimise, _tune, _zn
from ._objective import *  # noqa: F403
from ._optimise import *  # noqa: F403
from ._tune import *  # noqa: F403
from ._zn import *  # noqa: F403

__all__ = [*_objective.__all__, *_optimise.__all__, *_tune.__all__, *_zn.__all__]
