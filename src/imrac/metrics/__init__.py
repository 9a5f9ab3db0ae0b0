"""Step and tracking metrics (pure numerics)."""

from ._json import dataclass_to_dict, json_value
from ._running import RunningPercentiles, RunningTracking
from ._step import IntegralCriteria, StepInfo, integral_criteria, step_info, trapezoid_weights
from ._tracking import TrackingMetrics, tracking_metrics

__all__ = [
    "IntegralCriteria",
    "RunningPercentiles",
    "RunningTracking",
    "StepInfo",
    "TrackingMetrics",
    "dataclass_to_dict",
    "integral_criteria",
    "json_value",
    "step_info",
    "tracking_metrics",
    "trapezoid_weights",
]
