"""Real-time runtime: the safety layer (:mod:`imrac.runtime.safety`), the loop's clocks
(:mod:`imrac.runtime.clock`), the fixed-rate control loop that drives a
:class:`~imrac.hw.Device` with the simulation's controllers (:mod:`imrac.runtime.loop`), the
lock-free flags another process stops it with (:mod:`imrac.runtime.flag`) and the loop
thread's real-time class (:mod:`imrac.runtime.priority`)."""

from .clock import ClockError, probe_device_clock
from .flag import Flag, SharedFlag
from .loop import LoopConfig, RunReport, Sample, gain_names, run_realtime
from .priority import LOOP_RT_PRIORITY, enter_realtime, realtime_when
from .safety import (
    SAFETY_RANGES,
    Fault,
    SafetyConfig,
    SafetyDecision,
    SafetyError,
    SafetyEvent,
    SafetyLayer,
    Warning_,
)

__all__ = [
    "LOOP_RT_PRIORITY",
    "SAFETY_RANGES",
    "ClockError",
    "Fault",
    "Flag",
    "LoopConfig",
    "RunReport",
    "SafetyConfig",
    "SafetyDecision",
    "SafetyError",
    "SafetyEvent",
    "SafetyLayer",
    "Sample",
    "SharedFlag",
    "Warning_",
    "enter_realtime",
    "gain_names",
    "probe_device_clock",
    "realtime_when",
    "run_realtime",
]  # fmt: skip
