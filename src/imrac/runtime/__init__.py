"""Real-time runtime: the safety layer (:mod:`imrac.runtime.safety`), the loop's clocks
(:mod:`imrac.runtime.clock`), the fixed-rate control loop that drives a
:class:`~imrac.hw.Device` with the simulation's controllers (:mod:`imrac.runtime.loop`) and
the lock-free flags another process stops it with (:mod:`imrac.runtime.flag`)."""

from .clock import ClockError, probe_device_clock
from .flag import Flag, SharedFlag
from .loop import LoopConfig, RunReport, Sample, gain_names, run_realtime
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
    "gain_names",
    "probe_device_clock",
    "run_realtime",
]  # fmt: skip
