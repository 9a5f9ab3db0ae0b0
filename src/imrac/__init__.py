"""imrac: Initialized Model Reference Adaptive Control for lower-limb rehabilitation exoskeletons.

The numerics live in :mod:`imrac.plants`, :mod:`imrac.sim`, :mod:`imrac.control`,
:mod:`imrac.metrics` and :mod:`imrac.stability`; the command line in :mod:`imrac.cli`,
plots in :mod:`imrac.plotting` (optional matplotlib).
"""

from ._jitcache import purge_stale_caches

# Before any kernel module is imported: numba's cache does not see cross-module changes.
purge_stale_caches()

from .control import PD, PID, make_controller  # noqa: E402
from .plants import PRESETS, JointModel, PlantBatch, as_joint_model, get_preset  # noqa: E402
from .sim import simulate_loop, step_costs, step_response  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "PD",
    "PID",
    "PRESETS",
    "JointModel",
    "PlantBatch",
    "__version__",
    "as_joint_model",
    "get_preset",
    "make_controller",
    "simulate_loop",
    "step_costs",
    "step_response",
]
