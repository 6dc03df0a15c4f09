"""Safety clamps applied to every command before it reaches a device.

Each clamp returns the command actually sent together with how much it had to change,
so that a caller (and a test) can see what the hardware was told.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell.errors import TrajectoryError
from cell.hardware.trajectory import JointTrajectory
from robots import robotiq_2f140
from robots.joint_limits import JointLimits


@dataclass(frozen=True)
class ClampedTrajectory:
    """The trajectory sent after clamping, and by how much the request was changed.

    position_excess: largest amount [rad] a requested point lay outside the joint limits.
    velocity_excess: largest amount [rad/s] a requested step exceeded the velocity limit.
    """

    sent: JointTrajectory
    requested: JointTrajectory
    position_excess: float
    velocity_excess: float

    @property
    def clamped(self) -> bool:
        return self.position_excess > 0.0 or self.velocity_excess > 0.0


def clamp_trajectory(
    trajectory: JointTrajectory,
    q_current: np.ndarray,
    limits: JointLimits | None = None,
    max_start_offset: float = 0.05,
) -> ClampedTrajectory:
    """Clamp a trajectory to the joint and velocity limits (one UR5e's when None),
    starting from `q_current`.

    Positions are clipped into [q_min, q_max]; then every step is limited to
    qd_max * dt from the previously *sent* point, so the sent motion never outruns the
    velocity limit (it lags behind the request instead, and the lag shows in
    `velocity_excess`).

    Raises:
        TrajectoryError: the trajectory has the wrong joint count, or its first point is
            more than `max_start_offset` [rad] from `q_current` (it would jump).
    """
    limits = JointLimits.ur5e() if limits is None else limits
    q_current = np.asarray(q_current, dtype=np.float64)
    if trajectory.n_joints != q_current.size:
        raise TrajectoryError(f"trajectory has {trajectory.n_joints} joints, the arm has {q_current.size}")
    offset = np.abs(trajectory.q[0] - q_current)
    if np.max(offset) > max_start_offset:
        j = int(np.argmax(offset))
        raise TrajectoryError(
            f"trajectory starts {offset[j]:.3f} rad away from the arm's current position on joint {j} "
            f"(allowed {max_start_offset} rad); plan from the current joint state"
        )
    q_req = trajectory.q
    below, above = limits.q_min - q_req, q_req - limits.q_max
    position_excess = float(max(0.0, below.max(), above.max()))
    q_clipped = np.clip(q_req, limits.q_min, limits.q_max)

    dt = np.diff(np.concatenate([[0.0], trajectory.t]))
    moving = dt > 0
    if np.any(moving):
        steps = np.diff(np.concatenate([q_current[None], q_req]), axis=0)[moving]
        velocity_excess = float(np.max(np.abs(steps) / dt[moving, None] - limits.qd_max))
    else:
        velocity_excess = 0.0
    sent = np.empty_like(q_clipped)
    previous = q_current
    for i in range(len(dt)):  # sequential: each step is limited from the point actually sent before it
        step = q_clipped[i] - previous
        if dt[i] > 0:
            step = np.clip(step, -limits.qd_max * dt[i], limits.qd_max * dt[i])
        previous = previous + step
        sent[i] = previous
    return ClampedTrajectory(
        sent=JointTrajectory(trajectory.t, sent),
        requested=trajectory,
        position_excess=position_excess,
        velocity_excess=max(0.0, velocity_excess),
    )


@dataclass(frozen=True)
class GripCommand:
    """A gripper command as sent: target opening [m], force [N], speed [m/s]."""

    width: float
    force: float
    speed: float
    clamped: bool


def clamp_grip_command(width: float, force: float, speed: float) -> GripCommand:
    """Clamp a 2F-140 command into its stroke, force and speed ranges."""
    values = np.array([width, force, speed], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise TrajectoryError(f"gripper command has non-finite values: width={width}, force={force}, speed={speed}")
    w = float(np.clip(width, robotiq_2f140.MIN_OPENING, robotiq_2f140.MAX_OPENING))
    f = float(np.clip(force, *robotiq_2f140.GRIP_FORCE_RANGE))
    s = float(np.clip(speed, *robotiq_2f140.SPEED_RANGE))
    return GripCommand(w, f, s, clamped=(w, f, s) != (float(width), float(force), float(speed)))
