"""Step and tracking metrics (pure numerics)."""

from ._running import RunningPercentiles, RunningTracking
from ._step import IntegralCriteria, StepInfo, integral_criteria, step_info, trapezoid_weights
from ._tracking import TrackingMetrics, tracking_metrics

__all__ = [
    "IntegralCriteria",
    "RunningPercentiles",
    "RunningTracking",
    "StepInfo",
    "TrackingMetrics",
    "integral_criteria",
    "step_info",
    "tracking_metrics",
    "trapezoid_weights",
]
