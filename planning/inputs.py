"""The planner's inputs, checked once where they come in: the cell, the start, the cloud."""

from __future__ import annotations

import numpy as np

from grasping.cloud import check_object_cloud
from grasping.errors import InvalidCloudError
from planning.errors import PlanningError
from robots.cell_config import CellConfig
from robots.cell_model import CellModel
from robots.joint_limits import JointLimits


def cell_config_of(cell: CellModel | CellConfig) -> CellConfig:
    """The `CellConfig` of a `CellModel` (or a `CellConfig` itself)."""
    if isinstance(cell, CellConfig):
        return cell
    config = getattr(cell, "config", None)
    if not isinstance(config, CellConfig):
        raise PlanningError(f"expected a robots CellModel or CellConfig, got {type(cell).__name__}")
    return config


def check_start(q_start: np.ndarray) -> np.ndarray:
    """q_start as a (12,) float array within the joint limits, else `PlanningError`."""
    q = np.asarray(q_start, dtype=np.float64)
    if q.shape != (12,) or not np.all(np.isfinite(q)):
        raise PlanningError(f"q_start must be a finite (12,) vector [rad] (left then right), got shape {q.shape}")
    limits = JointLimits.ur5e_pair()
    lo, hi = limits.q_min, limits.q_max
    bad = np.flatnonzero((q < lo) | (q > hi))
    if len(bad):
        raise PlanningError(
            f"q_start joint {int(bad[0])} = {q[bad[0]]:.3f} rad is outside [{lo[bad[0]]:.3f}, {hi[bad[0]]:.3f}]"
        )
    return q


def check_cloud(points: np.ndarray | None) -> np.ndarray | None:
    """The object cloud (N, 3) [m] by `grasping.cloud`'s rule (None stays None), else `PlanningError`."""
    if points is None:
        return None
    try:
        return check_object_cloud(points)
    except InvalidCloudError as error:
        raise PlanningError(f"the object cloud [m, world] is not usable ({error}); pass None for no object") from None
