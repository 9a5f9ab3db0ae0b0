"""System identification: joint models ``b / a(s)`` from recorded voltage and angle."""

from . import _data, _estimate, _excite, _model
from ._data import *  # noqa: F403
from ._estimate import *  # noqa: F403
from ._excite import *  # noqa: F403
from ._model import *  # noqa: F403

__all__ = [*_data.__all__, *_estimate.__all__, *_excite.__all__, *_model.__all__]
