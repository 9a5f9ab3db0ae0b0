"""Controllers with an explicit-state ``step``, shared by the simulator and the real-time loop."""

from ._factory import CONTROLLER_GAINS, make_controller, parse_gains
from ._joints import PerJoint
from ._pid import (
    MAX_GAIN,
    PD,
    PID,
    ControllerError,
    LinearController,
    PIDState,
    StatefulController,
    pid_step,
)

__all__ = [
    "CONTROLLER_GAINS",
    "MAX_GAIN",
    "PD",
    "PID",
    "ControllerError",
    "LinearController",
    "PIDState",
    "PerJoint",
    "StatefulController",
    "make_controller",
    "parse_gains",
    "pid_step",
]
