"""The papers' experiments on the virtual exoskeleton (orchestration of the numerics, no I/O)."""

from ._gait import (
    CONTROLLERS,
    PAPER_INITIAL_GAINS,
    ExperimentError,
    GaitExperiment,
    GaitResult,
    joint_controllers,
    parse_controllers,
    run_gait_experiment,
)

__all__ = [
    "CONTROLLERS",
    "PAPER_INITIAL_GAINS",
    "ExperimentError",
    "GaitExperiment",
    "GaitResult",
    "joint_controllers",
    "parse_controllers",
    "run_gait_experiment",
]
