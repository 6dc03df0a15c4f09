"""The homing move, planned like any other motion of the cell.

From wherever the arms are to `cell.q_home`: a collision-free joint path of both arms
(`planning.motion_planner.JointSpacePlanner`: the straight line if it is free on the
dense check, else a detour), timed with jerk limits (`planning.timing`) at a share of
the joint limits, and returned as a one-segment plan ("home") that the plan validator
checks like the pick-lift plan before anything is sent. Nothing is known of the object
yet (homing comes before the capture), so the path is checked against the cell: table,
arms, grippers fully open (their largest outline).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from planning.collision_world import NOTHING_ALLOWED, CollisionWorld
from planning.motion_planner import JointSpacePlanner
from planning.pick_lift_plan import PickLiftPlan, Segment
from planning.planner_options import PlannerOptions
from planning.search import cell_config_of, check_start
from planning.timing import time_linear_path
from robots import robotiq_2f140 as gripper
from robots.joint_limits import JointLimits

if TYPE_CHECKING:
    from robots.cell_model import CellModel

HOME_TOLERANCE = 1e-3  # [rad] arms this close to home on every joint need no homing move


def at_home(cell: CellModel, q: np.ndarray) -> bool:
    """Whether the (12,) joint state [rad] is home on every joint (within `HOME_TOLERANCE`)."""
    return bool(np.max(np.abs(np.asarray(q, float) - cell.q_home)) <= HOME_TOLERANCE)


class HomingMove(NamedTuple):
    """plan: a `planning.PickLiftPlan` with the one segment "home" and no pair (`pair`
    None, `pair_index` -1); method: how its path was found ("direct", "via",
    "decoupled", "sequential" or the OMPL planner's name)."""

    plan: PickLiftPlan
    method: str


def plan_homing(
    cell: CellModel, q_start: np.ndarray, speed_scale: float = 0.5, planner_options: PlannerOptions | None = None
) -> HomingMove:
    """The homing move from `q_start` (12,) [rad] to `cell.q_home`.

    speed_scale: share (0, 1] of the joint velocity, acceleration and jerk limits.

    Raises:
        planning.PlanningError: the start is in collision or no free path was found.
    """
    options = PlannerOptions() if planner_options is None else planner_options
    q_start = check_start(q_start)
    widths = np.full(2, gripper.MAX_OPENING)
    world = CollisionWorld(cell_config_of(cell), None, options.voxel_size)
    motion = JointSpacePlanner(world, options.planner, options.max_tcp_step)
    path = motion.plan(q_start, np.asarray(cell.q_home, float), widths, NOTHING_ALLOWED, "both",
                       options.planning_time, options.seed)  # fmt: skip
    timed = time_linear_path(path.waypoints, JointLimits.ur5e_pair(speed_scale), options.sample_rate)
    plan = PickLiftPlan(
        t=timed.t,
        q=timed.q,
        qd=timed.qd,
        qdd=timed.qdd,
        segments=(Segment("home", 0.0, timed.duration),),
        gripper_commands=(),
        pair=None,  # type: ignore[arg-type]  # a transit has no pair
        pair_index=-1,
        assignment={},
        widths=np.tile(widths, (len(timed.t), 1)),
        timings={"motion": path.planning_time},
    )
    return HomingMove(plan, path.method)
