"""Running a plan read from a trajectory file (`cell run --trajectory FILE`).

The routine runs as always (home, capture, perceive, ..., validate, execute); its predict
and plan stages are answered by the file: the grasp source proposes the saved pair, the
planner hands back the saved plan once it has checked that the plan starts where the arms
are. The validate stage then checks every sample against the current cell and the
object as it is seen now (`planning.validate_plan`: limits, jerk, collisions), whether or
not the file was planned for this very cell (`SavedPlan.same_cell`).
"""

from __future__ import annotations

import numpy as np

from cell.pick_lift import GraspSource, Planner
from grasping.candidates import GraspCandidates
from planning.errors import PlanningError
from planning.pick_lift_plan import PickLiftPlan
from planning.trajectory_file import SavedPlan
from robots.cell_model import CellModel

START_TOLERANCE = 1e-3  # [rad] how far the arms may be from the saved plan's first sample


def saved_plan_source(saved: SavedPlan) -> GraspSource:
    """A grasp source that proposes the saved plan's pair, whatever the cloud."""
    candidates = GraspCandidates.from_pairs([saved.plan.pair], "trajectory file")

    def source(points: np.ndarray) -> GraspCandidates:
        return candidates

    return source


def saved_plan_planner(saved: SavedPlan) -> Planner:
    """A planner that hands back the saved plan, if it starts where the arms are."""

    def planner(cell: CellModel, candidates: GraspCandidates, points: np.ndarray, q_start: np.ndarray) -> PickLiftPlan:
        plan = saved.plan
        off = np.abs(plan.q[0] - np.asarray(q_start, dtype=np.float64))
        if off.max() > START_TOLERANCE:
            joint = int(np.argmax(off))
            raise PlanningError(
                f"the saved plan starts {off[joint]:.4f} rad away from the arms (joint {joint}); "
                f"it was planned from another start, so plan again from here (`cell plan`)"
            )
        return plan

    return planner
