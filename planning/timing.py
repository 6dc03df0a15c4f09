"""Jerk-limited time parameterisation of joint paths with Ruckig.

Ruckig's community edition plans state to state only, so every path is timed through a
scalar path parameter `s` planned by a 1-DoF Ruckig problem, rest to rest:

- a piecewise-linear joint path (OMPL's output) is timed per straight piece,
  `q(s) = q_a + s * u` with `u` the unit direction, so the arms follow exactly the
  straight lines that were collision-checked; the path-parameter limits are the tightest
  joint limit over |u_j| (velocity, acceleration and jerk are all linear in s's
  derivatives along a straight line, so the joint limits hold exactly);
- a dense curved path (a Cartesian segment solved by IK) is timed as one piece through a
  cubic spline `q(s)`, s in [0, 1]; every joint of both arms follows the same `s(t)`, so
  both arms start and end together and, for the lift, the two TCPs stay in the same
  relative pose at every instant. The curvature terms (q'' s_dot^2 ...) are bounded by
  using only a share of each limit for the tangential part and choosing the top speed so
  the centripetal part fits in the rest.

Every segment's duration is rounded up to a whole number of sample periods (Ruckig's
`minimum_duration`) so the concatenated plan samples on one fixed-rate grid (125 Hz, the
UR control loop, by default).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory
from scipy.interpolate import CubicSpline

from planning.errors import PlanningError
from robots.joint_limits import JointLimits

SAMPLE_RATE = 125.0  # [Hz]


class TimedPath(NamedTuple):
    """A path sampled at a fixed rate, starting at t = 0.

    t: (T,) [s]; q: (T, n) [rad]; qd: (T, n) [rad/s]; qdd: (T, n) [rad/s^2]. The last
    sample is the path's end, at rest.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def _scalar_profile(
    length: float, v: float, a: float, j: float, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest 1-DoF Ruckig profile over `length`, sampled every dt.

    Returns t (T,), s, s_dot, s_ddot; the duration is a whole number of dt, and the last
    sample is exactly (length, 0, 0).
    """
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [length], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    otg, traj = Ruckig(1), Trajectory(1)
    if otg.calculate(inp, traj) != Result.Working:
        raise PlanningError(f"Ruckig could not time a path of length {length!r} (limits v={v}, a={a}, j={j})")
    n = max(1, int(np.ceil(traj.duration / dt - 1e-9)))
    if n * dt > traj.duration + 1e-12:
        inp.minimum_duration = n * dt
        if otg.calculate(inp, traj) != Result.Working:
            raise PlanningError(f"Ruckig could not stretch a path of length {length!r} to {n * dt} s")
    t = np.arange(n + 1) * dt
    s, sd, sdd = np.empty(n + 1), np.empty(n + 1), np.empty(n + 1)
    for k, tk in enumerate(t):
        pos, vel, acc = traj.at_time(min(tk, traj.duration))
        s[k], sd[k], sdd[k] = pos[0], vel[0], acc[0]
    s[-1], sd[-1], sdd[-1] = length, 0.0, 0.0
    return t, s, sd, sdd


def _rest(q: np.ndarray) -> TimedPath:
    z = np.zeros((1, q.shape[-1]))
    return TimedPath(np.zeros(1), q.reshape(1, -1).copy(), z, z.copy())


def concatenate(paths: list[TimedPath]) -> TimedPath:
    """Join paths end to start (each next path starts where the last ended, at rest)."""
    if not paths:
        raise PlanningError("nothing to concatenate")
    t, q, qd, qdd = [paths[0].t], [paths[0].q], [paths[0].qd], [paths[0].qdd]
    offset = paths[0].duration
    for p in paths[1:]:
        t.append(p.t[1:] + offset)
        q.append(p.q[1:])
        qd.append(p.qd[1:])
        qdd.append(p.qdd[1:])
        offset += p.duration
    return TimedPath(np.concatenate(t), np.concatenate(q), np.concatenate(qd), np.concatenate(qdd))


def time_linear_path(waypoints: np.ndarray, limits: JointLimits, rate: float = SAMPLE_RATE) -> TimedPath:
    """Time a piecewise-linear joint path (K, n), stopping at each corner.

    Each straight piece is a rest-to-rest Ruckig profile of its length with the limits
    projected onto its direction, so the motion stays exactly on the checked lines.
    """
    waypoints = np.asarray(waypoints, dtype=np.float64)
    dt = 1.0 / rate
    pieces = [_rest(waypoints[0])]
    for qa, qb in zip(waypoints[:-1], waypoints[1:]):
        delta = qb - qa
        length = float(np.linalg.norm(delta))
        if length < 1e-9:
            continue
        u = np.abs(delta / length)
        nz = u > 1e-12
        v = float(np.min(limits.qd_max[nz] / u[nz]))
        a = float(np.min(limits.qdd_max[nz] / u[nz]))
        j = float(np.min(limits.qddd_max[nz] / u[nz]))
        t, s, sd, sdd = _scalar_profile(length, v, a, j, dt)
        dirn = delta / length
        pieces.append(TimedPath(t, qa + s[:, None] * dirn, sd[:, None] * dirn, sdd[:, None] * dirn))
    return concatenate(pieces)


def time_curved_path(
    waypoints: np.ndarray, limits: JointLimits, rate: float = SAMPLE_RATE, tangential_share: float = 0.6
) -> TimedPath:
    """Time a dense curved joint path (K, n), K >= 2, through one path parameter s in [0, 1].

    The waypoints are taken as equally spaced in s (they are equally spaced along the
    Cartesian line that produced them), joined by a cubic spline. `tangential_share` of
    each velocity/acceleration/jerk limit is given to the s-dot/s-ddot/s-dddot terms; the
    top speed is lowered until the curvature terms fit in the rest.
    """
    waypoints = np.asarray(waypoints, dtype=np.float64)
    if len(waypoints) < 2:
        return _rest(waypoints[0])
    if np.max(np.abs(waypoints[-1] - waypoints[0])) < 1e-12 and np.ptp(waypoints, axis=0).max() < 1e-12:
        return _rest(waypoints[0])
    s_knots = np.linspace(0.0, 1.0, len(waypoints))
    spline = CubicSpline(s_knots, waypoints, axis=0, bc_type="natural" if len(waypoints) > 2 else "not-a-knot")
    s_fine = np.linspace(0.0, 1.0, max(50, 8 * len(waypoints)))
    d1 = np.abs(spline(s_fine, 1)).max(axis=0) + 1e-12  # max |dq/ds| per joint
    d2 = np.abs(spline(s_fine, 2)).max(axis=0)
    d3 = np.abs(spline(s_fine, 3)).max(axis=0)
    share = tangential_share
    v = float(np.min(share * limits.qd_max / d1))
    # Centripetal |q''| v^2 within the remaining acceleration; |q'''| v^3 within the jerk.
    v = min(v, float(np.min(np.sqrt((1 - share) * limits.qdd_max / np.maximum(d2, 1e-12)))))
    v = min(v, float(np.min(np.cbrt((1 - share) * 0.5 * limits.qddd_max / np.maximum(d3, 1e-12)))))
    a = float(np.min(share * limits.qdd_max / d1))
    j = float(np.min(share * 0.5 * limits.qddd_max / d1))
    t, s, sd, sdd = _scalar_profile(1.0, v, a, j, 1.0 / rate)
    q = spline(s)
    dq = spline(s, 1)
    q[0], q[-1] = waypoints[0], waypoints[-1]
    return TimedPath(t, q, dq * sd[:, None], spline(s, 2) * sd[:, None] ** 2 + dq * sdd[:, None])


def hold(q: np.ndarray, duration: float, rate: float = SAMPLE_RATE) -> TimedPath:
    """Stand still at q (n,) for `duration` [s] (rounded up to whole samples)."""
    n = max(1, int(np.ceil(duration * rate - 1e-9)))
    t = np.arange(n + 1) / rate
    qs = np.repeat(np.asarray(q, float).reshape(1, -1), n + 1, axis=0)
    return TimedPath(t, qs, np.zeros_like(qs), np.zeros_like(qs))
