"""A timed joint trajectory for one arm: the unit every arm backend executes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cell.errors import TrajectoryError


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions at increasing times.

    t: (T,) [s] from the start of the motion, strictly increasing, t[0] >= 0.
    q: (T, n) [rad].
    Between samples the arm follows the straight line in joint space (the planner's
    samples are dense, ~100 Hz, so this is the planner's own curve to within its
    discretisation).
    """

    t: np.ndarray
    q: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        q = np.asarray(self.q, dtype=np.float64)
        if t.ndim != 1 or t.size < 1:
            raise TrajectoryError(f"trajectory times must be a non-empty (T,) array, got shape {t.shape}")
        if q.ndim != 2 or q.shape[0] != t.size:
            raise TrajectoryError(f"trajectory joints must be (T, n) with T = {t.size}, got shape {q.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise TrajectoryError("trajectory has non-finite times or joint values")
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            i = int(np.argmax(np.diff(t) <= 0.0))
            raise TrajectoryError(
                f"trajectory times must increase strictly; t[{i}] = {t[i]} >= t[{i + 1}] = {t[i + 1]}"
            )
        if t[0] < 0.0:
            raise TrajectoryError(f"trajectory must start at t >= 0 s, got t[0] = {t[0]}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "q", q)

    @property
    def duration(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t[-1])

    @property
    def n_joints(self) -> int:
        return int(self.q.shape[1])

    def sample(self, times: np.ndarray | float) -> np.ndarray:
        """Joint positions at `times` [s], (K, n) (or (n,) for a scalar); held at the ends."""
        scalar = np.ndim(times) == 0
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        if self.t.size == 1:
            out = np.repeat(self.q, times.size, axis=0)
        else:
            out = np.stack([np.interp(times, self.t, self.q[:, j]) for j in range(self.n_joints)], axis=-1)
        return out[0] if scalar else out

    def resampled(self, rate: float) -> JointTrajectory:
        """The same motion sampled every 1/`rate` [s] from 0 to the end (end included)."""
        if not rate > 0:
            raise TrajectoryError(f"resampling rate must be positive [Hz], got {rate}")
        n = int(np.floor(self.duration * rate + 1e-9)) + 1
        times = np.arange(n) / rate
        if times[-1] < self.duration - 1e-9:
            times = np.append(times, self.duration)
        return JointTrajectory(times, self.sample(times))

    def shifted(self) -> JointTrajectory:
        """The same motion with its time axis starting at 0."""
        return JointTrajectory(self.t - self.t[0], self.q)

    def slice(self, t0: float, t1: float) -> JointTrajectory:
        """The part between t0 and t1 [s], end points interpolated, re-based to start at 0."""
        if not t1 >= t0:
            raise TrajectoryError(f"slice needs t1 >= t0, got [{t0}, {t1}]")
        inside = self.t[(self.t > t0) & (self.t < t1)]
        times = np.concatenate([[t0], inside, [t1]]) if t1 > t0 else np.array([t0])
        return JointTrajectory(times - t0, self.sample(times))

    def reversed(self) -> JointTrajectory:
        """The same path run backwards with the same timing."""
        return JointTrajectory(self.t[-1] - self.t[::-1], self.q[::-1])

    @staticmethod
    def hold(q: np.ndarray, duration: float = 0.0) -> JointTrajectory:
        """Stay at `q` [rad] for `duration` [s]."""
        q = np.asarray(q, dtype=np.float64)
        if duration <= 0:
            return JointTrajectory(np.zeros(1), q[None])
        return JointTrajectory(np.array([0.0, duration]), np.stack([q, q]))


def min_jerk_trajectory(
    q_start: np.ndarray, q_goal: np.ndarray, qd_max: np.ndarray, qdd_max: np.ndarray, rate: float = 100.0
) -> JointTrajectory:
    """A straight joint-space move with a minimum-jerk (quintic) time law.

    The duration is the shortest for which the peak velocity (15/8 d/T) and peak
    acceleration (10/sqrt(3) d/T^2) of every joint stay within `qd_max` [rad/s] and
    `qdd_max` [rad/s^2]. Used for homing; the planner's trajectories are jerk-limited
    by Ruckig instead.
    """
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    d = np.abs(q_goal - q_start)
    if not np.any(d > 1e-9):
        return JointTrajectory.hold(q_goal)
    T = max(float(np.max(1.875 * d / qd_max)), float(np.max(np.sqrt(5.7735 * d / qdd_max))), 0.05)
    n = max(int(np.ceil(T * rate)), 2)
    times = np.linspace(0.0, T, n + 1)
    s = times / T
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    return JointTrajectory(times, q_start + blend[:, None] * (q_goal - q_start))
