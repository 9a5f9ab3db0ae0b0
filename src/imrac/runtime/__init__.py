"""Real-time runtime: the safety layer (:mod:`imrac.runtime.safety`), the loop's clocks
(:mod:`imrac.runtime.clock`) and the fixed-rate control loop that drives a
:class:`~imrac.hw.Device` with the simulation's controllers (:mod:`imrac.runtime.loop`)."""

from .clock import ClockError, probe_device_clock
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
    "LoopConfig",
    "RunReport",
    "SafetyConfig",
    "SafetyDecision",
    "SafetyError",
    "SafetyEvent",
    "SafetyLayer",
    "Sample",
    "Warning_",
    "gain_names",
    "probe_device_clock",
    "run_realtime",
]  # fmt: skip
