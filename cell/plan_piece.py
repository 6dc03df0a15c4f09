"""The part of a plan the cell sends as one arm motion, as a plan of its own.

`plan_piece(plan, names, t_from)` cuts consecutive segments out of a validated
`planning.PickLiftPlan` (times re-based to 0); `grasp_configuration(plan)` is where a
piece that carries the object takes it from. `blend_into(piece, offset, settle_time)`
makes the arms start `offset` (12,) [rad] away from the piece's start and fade that
offset out with a minimum-jerk law over `settle_time` [s]; the blended piece is a new
motion, so it is slowed down just enough (a uniform time stretch, which keeps the path)
that it stays within the joint velocity and acceleration limits, and the routine
validates it like a plan before it is sent. `plan_time_of(piece, t, t0, planned_span)` maps
a time along a sent (perhaps stretched) piece back to the plan's clock.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planning.pick_lift_plan import PickLiftPlan
from robots.joint_limits import JointLimits

_LIMIT_MARGIN = 1e-4  # relative headroom left under each limit by the stretch


def _interpolated(plan: PickLiftPlan, values: np.ndarray, t: float) -> np.ndarray:
    """`values` (T, n) of `plan` at time t [s], linearly interpolated: (n,)."""
    return np.array([np.interp(t, plan.t, values[:, j]) for j in range(values.shape[1])])


def _at(plan: PickLiftPlan, values: np.ndarray, t0: float, inside: np.ndarray) -> np.ndarray:
    """`values` (T, n) of `plan` at t0 (interpolated) followed by the samples `inside`."""
    return np.concatenate([_interpolated(plan, values, t0)[None], values[inside]])


def configuration_at(plan: PickLiftPlan, t: float) -> np.ndarray:
    """(12,) both arms' joints at plan time t [s] (interpolated)."""
    return _interpolated(plan, plan.q, t)


def grasp_configuration(plan: PickLiftPlan) -> np.ndarray | None:
    """(12,) both arms' joints where the plan's lift starts: at the grasp, where the object
    still stands as it was seen (None: the plan has no lift)."""
    lift = next((s for s in plan.segments if s.name == "lift"), None)
    if lift is None:
        return None
    return configuration_at(plan, lift.t0)


def plan_piece(plan: PickLiftPlan, names: tuple[str, ...], t_from: float | None = None) -> PickLiftPlan:
    """The consecutive segments `names` of `plan` from plan time `t_from` (default: their start),
    as a `PickLiftPlan` starting at t = 0 (its gripper commands dropped)."""
    segments = [plan.segment(n) for n in names]
    t0 = segments[0].t0 if t_from is None else float(t_from)
    t1 = segments[-1].t1
    inside = (plan.t > t0 + 1e-9) & (plan.t <= t1 + 1e-9)
    t = np.concatenate([[t0], plan.t[inside]]) - t0
    k0 = int(np.clip(np.searchsorted(plan.t, t0 - 1e-9), 0, len(plan.t) - 1))
    widths = np.concatenate([plan.widths[k0][None], plan.widths[inside]])  # exact values: the checks group by width
    span = t[-1]
    pieces = tuple(
        dataclasses.replace(s, t0=float(np.clip(s.t0 - t0, 0.0, span)), t1=float(np.clip(s.t1 - t0, 0.0, span)))
        for s in segments
    )
    return dataclasses.replace(
        plan,
        t=t,
        q=_at(plan, plan.q, t0, inside),
        qd=_at(plan, plan.qd, t0, inside),
        qdd=_at(plan, plan.qdd, t0, inside),
        widths=widths,
        segments=pieces,
        gripper_commands=(),
    )


def blend_into(piece: PickLiftPlan, offset: np.ndarray, settle_time: float) -> PickLiftPlan:
    """`piece` starting `offset` (12,) [rad] off its first point, the offset faded out over
    `settle_time` [s] (minimum jerk), time-stretched to keep within the UR5e velocity, acceleration and jerk limits (`JointLimits.ur5e_pair`)."""
    offset = np.asarray(offset, dtype=np.float64)
    t = piece.t
    T = min(float(settle_time), float(t[-1])) if t[-1] > 0 else 1.0
    s = np.clip(t / T, 0.0, 1.0)
    ramp = s < 1.0
    fade = 1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5)  # 1 -> 0
    fade_d = -(30 * s**2 - 60 * s**3 + 30 * s**4) / T * ramp
    fade_dd = -(60 * s - 180 * s**2 + 120 * s**3) / T**2 * ramp
    q = piece.q + fade[:, None] * offset
    qd = piece.qd + fade_d[:, None] * offset
    qdd = piece.qdd + fade_dd[:, None] * offset
    stretch = _stretch_for_limits(t, q, qd, qdd)
    segments = tuple(dataclasses.replace(g, t0=g.t0 * stretch, t1=g.t1 * stretch) for g in piece.segments)
    return dataclasses.replace(piece, t=t * stretch, q=q, qd=qd / stretch, qdd=qdd / stretch**2, segments=segments)


def plan_time_of(piece: PickLiftPlan, t_sent: float, t0: float, planned_span: float) -> float:
    """The plan time [s] the arms were driven to `t_sent` [s] into `piece`, a part of the plan
    that starts at plan time `t0` and lasted `planned_span` [s] before a blend
    (`blend_into`) stretched it: its clock runs slower by that stretch throughout."""
    sent_span = float(piece.t[-1])
    stretch = sent_span / planned_span if planned_span > 0 and sent_span > 0 else 1.0
    return float(t0) + float(t_sent) / stretch


def _stretch_for_limits(t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> float:
    """The smallest time stretch >= 1 that brings velocity, acceleration and jerk (reported
    and finite-differenced, as `planning.validation.check_limits` reads them) within the
    limits; a stretch s divides them by s, s^2 and s^3."""
    if len(t) < 2:
        return 1.0
    limits = JointLimits.ur5e_pair()
    vmax, amax, jmax = limits.qd_max, limits.qdd_max, limits.qddd_max
    dt = np.diff(t)[:, None]
    velocity = max(float(np.max(np.abs(qd) / vmax)), float(np.max(np.abs(np.diff(q, axis=0) / dt) / vmax)))
    acceleration = max(float(np.max(np.abs(qdd) / amax)), float(np.max(np.abs(np.diff(qd, axis=0) / dt) / amax)))
    jerk = float(np.max(np.abs(np.diff(qdd, axis=0) / dt) / jmax))
    need = max(velocity, np.sqrt(acceleration), np.cbrt(jerk))
    return 1.0 if need <= 1.0 else need * (1.0 + _LIMIT_MARGIN)
