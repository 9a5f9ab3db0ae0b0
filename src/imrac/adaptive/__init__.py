"""Adaptive controllers: MIT-rule MRAC / IMRAC of the 2019 (PID) and 2023 (PD) papers."""

from . import _analysis, _mit, _reference
from ._analysis import *  # noqa: F403
from ._mit import *  # noqa: F403
from ._reference import *  # noqa: F403

__all__ = [*_analysis.__all__, *_mit.__all__, *_reference.__all__]
