"""Step and tracking metrics (pure numerics)."""

from ._horizons import ae_horizons, first_reach_time, itae_horizon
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
    "ae_horizons",
    "dataclass_to_dict",
    "first_reach_time",
    "integral_criteria",
    "itae_horizon",
    "json_value",
    "step_info",
    "tracking_metrics",
    "trapezoid_weights",
]
