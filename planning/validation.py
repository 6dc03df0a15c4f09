"""The last check before a plan leaves the planner (and again before the cell runs it).

`validate_plan` re-derives everything from the plan's samples, trusting none of the
planner's bookkeeping: joint positions within the limits, velocities and accelerations
within the UR5e limits (the reported `qd`/`qdd` and the finite differences of the
samples), jerks within them (the finite differences of `qdd`), no collision anywhere, densely (the sampled path resampled so no gripper point
moves more than `max_tcp_step` between two checked configurations), with the allowed contacts and the carried object
implied by each segment's name, and both TCPs above the table top.
"""

from __future__ import annotations

import numpy as np

from planning.collision_world import FINGERS_ON_OBJECT, NOTHING_ALLOWED, CollisionWorld
from planning.errors import PlanValidationError
from planning.inputs import cell_config_of
from planning.motion_planner import resample
from planning.pick_lift_plan import PickLiftPlan
from planning.planner_options import PlannerOptions
from planning.rejection import collision_code
from robots import ur5e
from robots.cell_config import CellConfig
from robots.cell_model import CellModel
from robots.joint_limits import JointLimits

JOINT_NAMES_12 = tuple(f"{arm}_{name}" for arm in ("left", "right") for name in ur5e.JOINT_NAMES)
TRANSIT_SEGMENTS = ("approach_transit", "home")
CARRY_SEGMENTS = ("lift", "hold", "set_down")
_REL_TOL = 1e-6


def _first_violation(values: np.ndarray, limit: np.ndarray) -> tuple[int, int] | None:
    over = np.abs(values) > limit * (1 + _REL_TOL) + 1e-9
    if not over.any():
        return None
    k, j = np.argwhere(over)[0]
    return int(k), int(j)


def check_limits(plan: PickLiftPlan, velocity_scale: float = 1.0) -> None:
    """Joint position, velocity, acceleration and jerk limits; raises `PlanValidationError`."""
    t, q, qd, qdd = plan.t, plan.q, plan.qd, plan.qdd
    T = len(t)
    for name, arr in (("q", q), ("qd", qd), ("qdd", qdd)):
        if arr.shape != (T, 12) or not np.all(np.isfinite(arr)):
            raise PlanValidationError(f"plan.{name} must be a finite ({T}, 12) array, got shape {arr.shape}")
    if T < 2 or np.any(np.diff(t) <= 0):
        raise PlanValidationError("plan.t must hold at least 2 strictly increasing times")
    limits = JointLimits.ur5e_pair(velocity_scale)
    lo, hi = limits.q_min, limits.q_max
    bad = np.argwhere((q < lo - 1e-9) | (q > hi + 1e-9))
    if len(bad):
        k, j = bad[0]
        raise PlanValidationError(
            f"at t = {t[k]:.3f} s joint {JOINT_NAMES_12[j]} = {q[k, j]:.4f} rad is outside [{lo[j]:.4f}, {hi[j]:.4f}]"
        )
    vmax, amax, jmax = limits.qd_max, limits.qdd_max, limits.qddd_max
    dt = np.diff(t)[:, None]
    checks = (
        ("velocity", qd, vmax, "rad/s"),
        ("velocity (finite difference)", np.diff(q, axis=0) / dt, vmax, "rad/s"),
        ("acceleration", qdd, amax, "rad/s^2"),
        ("acceleration (finite difference)", np.diff(qd, axis=0) / dt, amax, "rad/s^2"),
        ("jerk (finite difference)", np.diff(qdd, axis=0) / dt, jmax, "rad/s^3"),
    )
    for what, values, limit, unit in checks:
        hit = _first_violation(values, limit)
        if hit is not None:
            k, j = hit
            raise PlanValidationError(
                f"at t = {t[k]:.3f} s joint {JOINT_NAMES_12[j]} {what} {values[k, j]:.3f} {unit} "
                f"exceeds the limit {limit[j]:.3f} {unit}"
            )


def _segment_of(plan: PickLiftPlan) -> np.ndarray:
    """Index into plan.segments of every sample (a boundary sample goes to the later segment)."""
    starts = np.array([s.t0 for s in plan.segments])
    return np.clip(np.searchsorted(starts, plan.t + 1e-9, side="right") - 1, 0, len(starts) - 1)


def _carry_reference(
    plan: PickLiftPlan, world: CollisionWorld, tcp: np.ndarray, carry_from: np.ndarray | None, has_object: bool
) -> np.ndarray | None:
    """(3,) mean TCP position [m] at which the object is where its cloud shows it (None: nothing carried)."""
    if carry_from is not None:
        return world.tcp_positions(np.asarray(carry_from, dtype=np.float64).reshape(1, 12))[0].mean(axis=0)
    lift_start = next((s.t0 for s in plan.segments if s.name == "lift"), None)
    if lift_start is not None:
        return tcp[int(np.argmin(np.abs(plan.t - lift_start)))].mean(axis=0)
    carried = [s.name for s in plan.segments if s.name in CARRY_SEGMENTS]
    if carried and has_object:
        raise PlanValidationError(
            f"segments {carried} carry the object but the plan has no lift segment to say where it was grasped: "
            "pass carry_from, the arms' configuration at the grasp"
        )
    return None


def validate_plan(
    cell: CellModel | CellConfig,
    plan: PickLiftPlan,
    object_points: np.ndarray | None,
    options: PlannerOptions = PlannerOptions(),
    world: CollisionWorld | None = None,
    carry_from: np.ndarray | None = None,
) -> None:
    """Raise `PlanValidationError` (naming the time and the joint or link) unless the plan is safe.

    Args:
        cell: the `robots.CellModel` (or `CellConfig`) the plan is for.
        plan: the plan to check.
        object_points: (N, 3) object cloud [m] in the world frame, or None.
        options: resolution (`max_tcp_step`), table clearance, voxel size, limit scale.
        world: a collision world already built for this cell and object (else built here).
        carry_from: (12,) the arms' configuration at the grasp, where `object_points` show
            the object: in the carrying segments (`CARRY_SEGMENTS`) it moves with the TCPs
            from there. None: the start of the plan's lift segment; a plan that carries
            the object but has no lift segment (a piece of one) must give it.
    """
    check_limits(plan, options.velocity_scale)
    if not plan.segments:
        raise PlanValidationError("the plan has no segments")
    if abs(plan.segments[0].t0 - plan.t[0]) > 1e-6 or abs(plan.segments[-1].t1 - plan.t[-1]) > 1e-6:
        raise PlanValidationError("the plan's segments do not cover its time span")
    if plan.widths.shape != (len(plan.t), 2):
        raise PlanValidationError(f"plan.widths must be ({len(plan.t)}, 2), got {plan.widths.shape}")
    if world is None:
        world = CollisionWorld(cell_config_of(cell), object_points, options.voxel_size)

    tcp = world.tcp_positions(plan.q)  # (T, 2, 3)
    low = np.argwhere(tcp[..., 2] < 0.0)
    if len(low):
        k, a = low[0]
        raise PlanValidationError(
            f"at t = {plan.t[k]:.3f} s the {('left', 'right')[a]} TCP is below the table top (z = {tcp[k, a, 2]:.4f} m)"
        )

    seg_index = _segment_of(plan)
    tcp_ref = _carry_reference(plan, world, tcp, carry_from, object_points is not None)
    for s_i, seg in enumerate(plan.segments):
        idx = np.flatnonzero(seg_index == s_i)
        if len(idx) == 0:
            continue
        # Include the previous sample so the motion into this segment is checked too.
        idx = np.concatenate([[max(idx[0] - 1, 0)], idx]) if idx[0] > 0 else idx
        allow = NOTHING_ALLOWED if seg.name in TRANSIT_SEGMENTS else FINGERS_ON_OBJECT
        for w in np.unique(plan.widths[idx], axis=0):
            part = idx[np.all(plan.widths[idx] == w, axis=1)]
            dense, where = resample(plan.q[part], options.max_tcp_step)
            offsets = None
            if seg.name in CARRY_SEGMENTS and tcp_ref is not None:
                offsets = world.tcp_positions(dense).mean(axis=1) - tcp_ref
            hit = world.first_collision(dense, w, allow, offsets)
            if hit is not None:
                k_dense, report = hit
                t_hit = float(np.interp(where[k_dense], np.arange(len(part)), plan.t[part]))
                raise PlanValidationError(
                    f"at t = {t_hit:.3f} s (segment {seg.name}): {report.reason()}", collision_code(report.pairs)
                )
