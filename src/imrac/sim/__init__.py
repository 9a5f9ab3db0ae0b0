"""The one simulation engine: exact continuous closed loop (view a) and sampled loop (view b)."""

from ._closed_loop import (
    CRITERIA,
    ClosedLoop,
    SimulationError,
    closed_loop,
    sample_times,
    step_costs,
)
from ._open_loop import simulate_open_loop
from ._sampled import LinearJoints, LoopRecord, PlantStepper, ZOHPlant, simulate_loop
from ._stats import TrackingStats, leg_tracking_stats, tracking_stats
from ._step import (
    MAX_PROBED_DELAY,
    SampledMargins,
    StepResponse,
    sampled_loop_margins,
    sampled_loop_poles,
    sampled_loop_radius,
    step_response,
)

__all__ = [
    "CRITERIA",
    "MAX_PROBED_DELAY",
    "ClosedLoop",
    "LinearJoints",
    "LoopRecord",
    "PlantStepper",
    "SampledMargins",
    "SimulationError",
    "StepResponse",
    "TrackingStats",
    "ZOHPlant",
    "closed_loop",
    "leg_tracking_stats",
    "sample_times",
    "sampled_loop_margins",
    "sampled_loop_poles",
    "sampled_loop_radius",
    "simulate_loop",
    "simulate_open_loop",
    "step_costs",
    "step_response",
    "tracking_stats",
]
