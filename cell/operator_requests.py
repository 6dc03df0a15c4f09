"""What the routine asks the operator before it commands the cell (`cell.motion_request`)."""

from __future__ import annotations

import numpy as np

from cell.gripper_steps import close_forces
from cell.hardware.bimanual_cell import SIDES
from cell.homing import HomingMove
from cell.motion_request import MotionRequest
from cell.pick_lift_options import PickLiftOptions
from cell.plan_heights import planned_lift
from cell.report import Artifacts
from cell.stages import Stage
from planning.pick_lift_plan import PickLiftPlan
from robots.cell_model import CellModel


def homing_request(cell: CellModel, q_now: np.ndarray, move: HomingMove | None) -> MotionRequest:
    """The go-ahead for homing from `q_now` (12,) [rad] along `move` (None: the arms are home)
    and for activating and opening the grippers."""
    grippers = "both grippers are activated if they are not (their fingers travel) and open fully"
    if move is None:
        return MotionRequest(Stage.HOME, f"the arms are home and stay there; {grippers}")
    travel = np.abs(cell.q_home - q_now).reshape(2, 6)
    details = tuple(
        f"{side} arm: largest joint move {np.degrees(travel[k].max()):.0f} deg (joint {int(travel[k].argmax())})"
        for k, side in enumerate(SIDES)
    )
    return MotionRequest(
        Stage.HOME,
        f"both arms move home along a planned, collision-checked path ({move.method}, {move.plan.duration:.1f} s); "
        f"then {grippers}",
        details,
        move.plan.duration,
    )


def plan_request(cell: CellModel, plan: PickLiftPlan, artifacts: Artifacts, options: PickLiftOptions) -> MotionRequest:
    """The go-ahead for the whole pick-lift `plan` (what each arm takes, the forces, the lift)."""
    lift = planned_lift(cell, plan)
    force = close_forces(plan, options)
    details = []
    for side in SIDES:
        grasp = plan.grasp_for(side)
        x, y, z = grasp.position
        details.append(
            f"{side} arm takes the {plan.assignment[side]} grasp at ({x:.3f}, {y:.3f}, {z:.3f}) m, "
            f"closes with {force[side]:.0f} N"
        )
    return MotionRequest(
        Stage.APPROACH,
        f"pick-lift with pair #{plan.pair_index} (quality {plan.pair.quality:.2f}): both arms approach, both grippers "
        f"close, lift {100 * lift:.0f} cm, hold, set down, open, retreat and go home ({plan.duration:.1f} s)",
        tuple(details),
        plan.duration,
        artifacts,
    )
