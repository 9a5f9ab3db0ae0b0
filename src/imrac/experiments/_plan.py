"""The session plan: one controller specification plus the exercise gives everything a loop
needs — the four-joint controller for both legs, their references, the limits the safety
layer enforces.  ``imrac run`` and the web's live session build their loops from it;
``experiment gait`` and ``campaign`` (one leg, many plants) still build their controllers
with :func:`~imrac.experiments.joint_controllers`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..control._joints import PerJoint
from ..trajectories import (
    DEFAULT_RANGE_OF_MOTION,
    RangeOfMotion,
    Trajectory,
    TrajectoryError,
    gait_reference,
    load_trajectory_csv,
)
from ._spec import ControllerSpec, SpecError

FloatArray = NDArray[np.float64]

__all__ = ["Exercise", "SessionPlan", "exercise_references", "plan_session"]


@dataclass(frozen=True)
class Exercise:
    """What the patient does.

    Parameters
    ----------
    duration_s : float
    stride_s : float
        Stride period (and the start-up ramp), s.
    amplitude : float
        Scale of the normal gait's deviation from standing (0..1.5).
    speed_class : str
        Schwartz 2008 speed class of the gait curve.
    limits : RangeOfMotion
        The patient's range of motion: the walk must stay inside it, and it is the safety
        layer's soft limit.
    csv_text : str, optional
        A trajectory CSV (``t_s, hip_deg, knee_deg``) instead of the gait, both legs alike.
    csv_name : str
        Its name, for the description.
    """

    duration_s: float = 10.0
    stride_s: float = 2.5
    amplitude: float = 0.5
    speed_class: str = "Free"
    limits: RangeOfMotion = DEFAULT_RANGE_OF_MOTION
    csv_text: str | None = None
    csv_name: str = "trajectory.csv"


@dataclass(frozen=True)
class SessionPlan:
    """A loop, ready to run.

    Attributes
    ----------
    spec : ControllerSpec
    exercise : Exercise
    controller : PerJoint
        Four joints, LH LK RH RK (one controller object per joint kind: state is explicit).
    reference : ndarray (K, 4)
        Desired angles, rad; the right leg half a stride after the left (gait).
    limits : RangeOfMotion
    description : str
    """

    spec: ControllerSpec
    exercise: Exercise
    controller: PerJoint
    reference: FloatArray
    limits: RangeOfMotion
    description: str

    @property
    def leg_controllers(self) -> list[Any]:
        """``[hip, knee]`` (one leg: the simulated experiments and campaigns)."""
        return list(self.controller.controllers[:2])

    @property
    def leg_reference(self) -> FloatArray:
        """Left leg's reference (K, 2)."""
        return self.reference[:, :2]

    @property
    def initial_gains(self) -> dict[str, dict[str, float]]:
        """``{joint: {gain: value}}``."""
        return self.spec.initial_gains()


def exercise_references(ex: Exercise, dt: float) -> tuple[Trajectory, Trajectory, str]:
    """Left and right references of ``ex`` at period ``dt`` and their description
    (validated: raises :class:`TrajectoryError` outside the range of motion)."""
    if ex.csv_text is not None:
        t = load_trajectory_csv(ex.csv_text, dt=dt, duration_s=ex.duration_s, ramp_s=ex.stride_s,
                                limits=ex.limits)  # fmt: skip
        return t, t, f"{ex.csv_name} (both legs), start-up ramp {ex.stride_s:g} s"
    kw = {"stride_s": ex.stride_s, "amplitude": ex.amplitude, "duration_s": ex.duration_s,
          "dt": dt, "limits": ex.limits}  # fmt: skip
    left = gait_reference(ex.speed_class, **kw)  # type: ignore[arg-type]
    right = gait_reference(ex.speed_class, phase_s=ex.stride_s / 2, **kw)  # type: ignore[arg-type]
    return left, right, left.description + "; right leg half a stride later"


def plan_session(spec: ControllerSpec, exercise: Exercise) -> SessionPlan:
    """The plan of ``exercise`` under ``spec`` (validated; raises :class:`TrajectoryError`
    when the walk leaves the range of motion).

    Examples
    --------
    >>> from imrac.experiments import controller_spec, GaitExperiment
    >>> spec = controller_spec(GaitExperiment(), "imrac-zn")
    >>> p = plan_session(spec, Exercise(duration_s=1.0))
    >>> p.reference.shape, p.controller.n_joints
    ((1000, 4), 4)
    """
    if not isinstance(spec, ControllerSpec):
        raise SpecError("plan_session needs a ControllerSpec")
    left, right, description = exercise_references(exercise, spec.dt)
    hip, knee = spec.controllers()
    ref = np.column_stack([left.angles_rad, right.angles_rad])
    if not np.all(np.isfinite(ref)):
        raise TrajectoryError("the reference holds non-finite angles")
    return SessionPlan(spec, exercise, PerJoint([hip, knee, hip, knee]), ref, exercise.limits,
                       description)  # fmt: skip
