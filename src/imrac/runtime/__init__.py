"""Real-time runtime: the safety layer (:mod:`imrac.runtime.safety`) and the fixed-rate
control loop that drives a :class:`~imrac.hw.Device` with the simulation's controllers
(:mod:`imrac.runtime.loop`)."""

from .safety import Fault, SafetyConfig, SafetyDecision, SafetyEvent, SafetyLayer, Warning_

__all__ = ["Fault", "SafetyConfig", "SafetyDecision", "SafetyEvent", "SafetyLayer", "Warning_"]
