"""Inverse kinematics, collision checking, motion planning and timing for the two arms."""

from planning.deployability import GraspChecks, PairChecks, deployable_pairs, grasp_checks, select_deployable
from planning.errors import NoFeasiblePairError, PlanningError, PlanValidationError, UnreachableError
from planning.pick_lift_plan import GripperCommand, PickLiftPlan, Segment
from planning.planner_options import PlannerOptions
from planning.rejection import PlanStage, Rejection, RejectionCode, count_by_code
from planning.search import plan_pick_lift
from planning.validation import validate_plan

__all__ = [
    "GraspChecks",
    "GripperCommand",
    "NoFeasiblePairError",
    "PairChecks",
    "PickLiftPlan",
    "PlanStage",
    "PlanValidationError",
    "PlannerOptions",
    "PlanningError",
    "Rejection",
    "RejectionCode",
    "Segment",
    "UnreachableError",
    "count_by_code",
    "deployable_pairs",
    "grasp_checks",
    "plan_pick_lift",
    "select_deployable",
    "validate_plan",
]
