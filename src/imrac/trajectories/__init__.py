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

from ._csv import MAX_CSV_BYTES, MAX_CSV_ROWS, load_trajectory_csv, read_trajectory_text
from ._gait import (
    GAIT_DATA_SOURCE,
    MAX_AMPLITUDE,
    SPEED_CLASSES,
    NormativeGait,
    gait_reference,
    normative_gait,
)
from ._sine import sine_reference
from ._trajectory import (
    DEFAULT_RANGE_OF_MOTION,
    RangeOfMotion,
    Trajectory,
    TrajectoryError,
    check_range_of_motion,
)

__all__ = [
    "DEFAULT_RANGE_OF_MOTION",
    "GAIT_DATA_SOURCE",
    "MAX_AMPLITUDE",
    "MAX_CSV_BYTES",
    "MAX_CSV_ROWS",
    "SPEED_CLASSES",
    "NormativeGait",
    "RangeOfMotion",
    "Trajectory",
    "TrajectoryError",
    "check_range_of_motion",
    "gait_reference",
    "load_trajectory_csv",
    "normative_gait",
    "read_trajectory_text",
    "sine_reference",
]
