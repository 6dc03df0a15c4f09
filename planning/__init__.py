"""Inverse kinematics, collision checking, motion planning and timing for the two arms."""

from planning.errors import NoFeasiblePairError, PlanningError, PlanValidationError, UnreachableError
from planning.pick_lift_plan import GripperCommand, PickLiftPlan, Segment
from planning.planner_options import PlannerOptions
from planning.search import plan_pick_lift
from planning.validation import validate_plan

__all__ = [
    "GripperCommand",
    "NoFeasiblePairError",
    "PickLiftPlan",
    "PlanValidationError",
    "PlannerOptions",
    "PlanningError",
    "Segment",
    "UnreachableError",
    "plan_pick_lift",
    "validate_plan",
]
