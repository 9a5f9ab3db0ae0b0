"""imrac: Initialized Model Reference Adaptive Control for lower-limb rehabilitation exoskeletons.

The numerics live in :mod:`imrac.plants`, :mod:`imrac.sim`, :mod:`imrac.control`,
:mod:`imrac.metrics` and :mod:`imrac.stability`; the command line in :mod:`imrac.cli`,
plots in :mod:`imrac.plotting` (optional matplotlib).

The names below are imported on first use (PEP 562): ``import imrac`` loads neither numpy
nor numba, so the command line starts at once and the Raspberry Pi relay
(:mod:`imrac.hw.relay`) runs with the standard library and pyserial alone.
"""

from __future__ import annotations

import importlib

TYPE_CHECKING = False  # typing.TYPE_CHECKING without importing typing (~5 ms); mypy knows it
if TYPE_CHECKING:
    from typing import Any

    from .control import PD, PID, make_controller
    from .experiments import run_gait_experiment
    from .plants import PRESETS, JointModel, PlantBatch, as_joint_model, get_preset
    from .sim import simulate_loop, step_costs, step_response
    from .tuning import tune

__version__ = "0.1.0"

# name -> the subpackage that defines it
_LAZY = {
    "PD": "control",
    "PID": "control",
    "make_controller": "control",
    "PRESETS": "plants",
    "JointModel": "plants",
    "PlantBatch": "plants",
    "as_joint_model": "plants",
    "get_preset": "plants",
    "simulate_loop": "sim",
    "step_costs": "sim",
    "step_response": "sim",
    "tune": "tuning",
    # not "identify": that name is the subpackage imrac.identify (its function is
    # imrac.identify.identify); binding the function here would hide the package.
    "run_gait_experiment": "experiments",
}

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
    "run_gait_experiment",
    "simulate_loop",
    "step_costs",
    "step_response",
    "tune",
]


# Hidden from type checkers: they see the imports above, and an unknown name stays an error.
if not TYPE_CHECKING:

    def __getattr__(name: str) -> Any:
        sub = _LAZY.get(name)
        if sub is None:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{sub}", __name__), name)
        globals()[name] = value  # once: later lookups are plain attribute reads
        return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
