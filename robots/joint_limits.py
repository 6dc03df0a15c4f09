"""Joint limits of one arm or of several side by side: the one type the planner's timing,
the plan checks and the hardware clamps all take."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots import ur5e
from robots.errors import RobotsError


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, (n,) each: position [rad], velocity [rad/s], acceleration
    [rad/s^2] and jerk [rad/s^3] (the rates are magnitudes, the same both ways)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    qddd_max: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.asarray(getattr(self, name), dtype=np.float64).copy() for name in _FIELDS]
        shapes = {a.shape for a in arrays}
        if len(shapes) != 1 or arrays[0].ndim != 1:
            raise RobotsError(f"joint limits are (n,) arrays of one length, got shapes {[a.shape for a in arrays]}")
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(arrays[0] > arrays[1]):
            raise RobotsError("joint limits must be finite with q_min <= q_max")
        if any(np.any(a <= 0.0) for a in arrays[2:]):
            raise RobotsError("velocity, acceleration and jerk limits must be positive")
        for name, array in zip(_FIELDS, arrays, strict=True):
            array.flags.writeable = False
            object.__setattr__(self, name, array)

    @property
    def n_joints(self) -> int:
        return len(self.q_min)

    @classmethod
    def ur5e(cls) -> JointLimits:
        """One UR5e's limits (`robots.ur5e`)."""
        return cls(ur5e.Q_MIN, ur5e.Q_MAX, ur5e.QD_MAX, ur5e.QDD_MAX, ur5e.QDDD_MAX)

    @classmethod
    def ur5e_pair(cls, scale: float = 1.0) -> JointLimits:
        """Both arms of the cell (12 joints, left then right), rates scaled by `scale`."""
        return cls.ur5e().tiled(2).scaled(scale)

    def tiled(self, n_arms: int) -> JointLimits:
        """These limits for `n_arms` arms side by side, (n_arms * n,) each."""
        return JointLimits(*(np.tile(getattr(self, name), n_arms) for name in _FIELDS))

    def scaled(self, scale: float) -> JointLimits:
        """Velocity, acceleration and jerk times `scale` in (0, 1]; positions unchanged."""
        if not 0.0 < scale <= 1.0:
            raise RobotsError(f"limit scale must be in (0, 1], got {scale!r}")
        return JointLimits(self.q_min, self.q_max, self.qd_max * scale, self.qdd_max * scale, self.qddd_max * scale)


_FIELDS = ("q_min", "q_max", "qd_max", "qdd_max", "qddd_max")
