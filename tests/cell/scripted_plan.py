"""A scripted pick-lift plan for tests: a bar on the table, taken top-down at both ends.

It builds a real `planning.PickLiftPlan` (IK for each waypoint, minimum-jerk joint
moves between them) without the search, so the routine's tests do not depend on the
planner's choices and run fast.
"""

from __future__ import annotations

import numpy as np

from cell.hardware.trajectory import min_jerk_trajectory
from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from planning.ik import solve_grasp
from planning.pick_lift_plan import GripperCommand, PickLiftPlan, Segment
from robots import robotiq_2f140 as gripper
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import build_object
from spatial import pose

BAR = (0.06, 0.60, 0.06)  # [m] x, y, z
GRASP_Y = 0.24  # [m] grasps at y = +-GRASP_Y
LIFT = 0.10  # [m]


def bar_object():
    return build_object(
        "bar", "test", [Primitive("box", np.array(BAR), pose(translation=(0.0, 0.0, BAR[2] / 2)))], 500.0
    )


def bar_candidates(points=None) -> GraspCandidates:
    """A grasp source proposing `bar_pair` alone, whatever the cloud."""
    return GraspCandidates.from_pairs([bar_pair()], "scripted")


def bar_pair() -> BimanualGrasp:
    grasps = []
    for y in (GRASP_Y, -GRASP_Y):
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # approach down, closing along world x
        T[:3, 3] = (0.0, y, BAR[2] / 2 + gripper.GRASP_DEPTH)
        grasps.append(Grasp(T, BAR[0]))
    return BimanualGrasp(grasps[0], grasps[1], 0.9)


def _ik(cell, arm: str, T_world_grasp: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    T_base = np.linalg.inv(cell.config.arm(arm).T_world_base) @ T_world_grasp
    return solve_grasp(T_base, q_ref)[0]


def _raised(T: np.ndarray, dz: float) -> np.ndarray:
    out = T.copy()
    out[2, 3] += dz
    return out


def scripted_plan(cell, candidates: GraspCandidates, points, q_start, rate: float = 100.0) -> PickLiftPlan:
    """The planner signature of `planning.plan_pick_lift`; plans the first pair (left = first)."""
    pair = candidates.pair(0)
    targets = {"left": pair.first.pose, "right": pair.second.pose}

    def both(dz: float, q_ref: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [_ik(cell, a, _raised(targets[a], dz), q_ref[k * 6 : k * 6 + 6]) for k, a in enumerate(("left", "right"))]
        )

    q_above = both(0.12, q_start)
    q_grasp = both(0.0, q_above)
    q_lift = both(LIFT, q_grasp)
    waypoints = [
        ("approach_transit", q_above),
        ("approach", q_grasp),
        ("close", None),
        ("lift", q_lift),
        ("hold", None),
        ("set_down", q_grasp),
        ("open", None),
        ("retreat", q_above),
        ("home", np.asarray(q_start, float)),
    ]
    qd = np.full(12, 0.8)
    qdd = np.full(12, 1.5)
    t_all, q_all, segments = [np.zeros(1)], [np.asarray(q_start, float)[None]], []
    t_now, q_now = 0.0, np.asarray(q_start, float)
    for name, goal in waypoints:
        if goal is None:
            duration = 1.0 if name != "hold" else 0.5
            times = np.arange(1, int(duration * rate) + 1) / rate
            q_seg = np.repeat(q_now[None], times.size, axis=0)
        else:
            move = min_jerk_trajectory(q_now, goal, qd, qdd, rate)
            times, q_seg = move.t[1:], move.q[1:]
            if times.size == 0:
                times, q_seg = np.array([1.0 / rate]), q_now[None]
        segments.append(Segment(name, t_now, t_now + float(times[-1])))
        t_all.append(t_now + times)
        q_all.append(q_seg)
        t_now, q_now = t_now + float(times[-1]), q_seg[-1]
    t, q = np.concatenate(t_all), np.concatenate(q_all)
    close_t, open_t = segments[2].t0, segments[6].t0
    commands = tuple(
        [GripperCommand(close_t, a, "close", 0.0, 80.0) for a in ("left", "right")]
        + [GripperCommand(open_t, a, "open", gripper.MAX_OPENING, 80.0) for a in ("left", "right")]
    )
    widths = np.full((t.size, 2), gripper.MAX_OPENING)
    return PickLiftPlan(
        t=t,
        q=q,
        qd=np.gradient(q, t, axis=0),
        qdd=np.zeros_like(q),
        segments=tuple(segments),
        gripper_commands=commands,
        pair=pair,
        pair_index=0,
        assignment={"left": "first", "right": "second"},
        widths=widths,
    )
