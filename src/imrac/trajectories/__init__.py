"""Joint reference trajectories: real walking (Schwartz 2008), sinusoid, user CSV (pure numerics).

All angles are in rad and times in s (degrees only at the edges, in names ending ``_deg``).
Conventions match :mod:`imrac.plants`: hip flexion positive, knee (relative) flexion positive,
zero = upright standing leg.  Every generator returns a :class:`Trajectory` sampled at the
control period and checked against a :class:`RangeOfMotion`.

The packaged gait data ``data/schwartz2008_sagittal.csv`` is CC BY-SA 4.0; its attribution is
:data:`GAIT_DATA_SOURCE` and ``data/README.md``.

Examples
--------
>>> from imrac.trajectories import gait_reference
>>> ref = gait_reference("Free", stride_s=2.5, amplitude=0.6, duration_s=20.0)
>>> ref.angles_rad.shape, ref.dt
((20000, 2), 0.001)
"""

from . import _csv, _gait, _sine, _trajectory
from ._csv import *  # noqa: F403
from ._gait import *  # noqa: F403
from ._sine import *  # noqa: F403
from ._trajectory import *  # noqa: F403

__all__ = [*_csv.__all__, *_gait.__all__, *_sine.__all__, *_trajectory.__all__]
