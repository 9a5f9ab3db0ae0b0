"""The papers' experiments on the virtual exoskeleton, the controller specification, its
design for the loop that runs and the session plan (orchestration of the numerics, no I/O)."""

from ._design import (
    DESIGN_METHODS,
    DesignError,
    DesignResult,
    DesignSettings,
    closed_loop_model,
    design_controller,
    fixed_gains,
)
from ._gait import (
    CONTROLLERS,
    JOINTS,
    PAPER_INITIAL_GAINS,
    ExperimentError,
    GaitExperiment,
    GaitResult,
    controller_spec,
    design_settings,
    designed_spec,
    joint_controllers,
    parse_controllers,
    robust_options,
    run_gait_experiment,
)
from ._plan import Exercise, SessionPlan, exercise_references, plan_session
from ._spec import LAWS, SPEC_VERSION, ControllerSpec, JointSpec, SpecError, models_digest

__all__ = [
    "CONTROLLERS",
    "DESIGN_METHODS",
    "JOINTS",
    "LAWS",
    "PAPER_INITIAL_GAINS",
    "SPEC_VERSION",
    "ControllerSpec",
    "DesignError",
    "DesignResult",
    "DesignSettings",
    "Exercise",
    "ExperimentError",
    "GaitExperiment",
    "GaitResult",
    "JointSpec",
    "SessionPlan",
    "SpecError",
    "closed_loop_model",
    "controller_spec",
    "design_controller",
    "design_settings",
    "designed_spec",
    "exercise_references",
    "fixed_gains",
    "joint_controllers",
    "models_digest",
    "parse_controllers",
    "plan_session",
    "robust_options",
    "run_gait_experiment",
]
