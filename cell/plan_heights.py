"""How high a plan carries the grippers: the mean height of both tool frames along it."""

from __future__ import annotations

import numpy as np

from planning.pick_lift_plan import PickLiftPlan
from robots.cell_model import CellModel


def tool_height(cell: CellModel, plan: PickLiftPlan, t: float) -> float:
    """Mean z [m, world] of both arms' tool frames at plan time t [s]."""
    return float(np.mean([T[2, 3] for T in cell.tool_poses(plan.sample(t))]))


def planned_lift(cell: CellModel, plan: PickLiftPlan) -> float:
    """How far [m] the plan's `lift` segment raises the tool frames."""
    seg = plan.segment("lift")
    return tool_height(cell, plan, seg.t1) - tool_height(cell, plan, seg.t0)
