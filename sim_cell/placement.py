"""Random stable resting poses of an object on the table top, between the two arms."""

from __future__ import annotations

import numpy as np
import trimesh

from robots.cell_config import CellConfig, load_cell_config
from sim_cell.errors import ObjectError
from sim_cell.objects.sim_object import SimObject
from spatial import yaw_rotation

XY_OFFSET = 0.08  # [m] largest random shift of the object's footprint centre from the cell centre
YAW_TRIES = 32
# [m] kept between the footprint and the workspace's sides: the cell's perception refuses an
# object within 5 mm of them (cut by the border), and the Kinects' noise spreads its cloud.
WORKSPACE_CLEARANCE = 0.02


def stable_orientations(
    obj: SimObject, min_probability: float = 0.05, max_poses: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (K, 3, 3) of the object's stable resting faces other than upright, and their probabilities (K,).

    From `trimesh.poses.compute_stable_poses` (quasi-static: the convex hull face under
    the centre of mass); upright (the identity) is excluded, as callers draw it separately.
    """
    transforms, probabilities = trimesh.poses.compute_stable_poses(obj.mesh, center_mass=obj.com, n_samples=1)
    keep = []
    for T, p in zip(transforms, probabilities):
        tilt = np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0)))  # how far object z leans from world z
        if p >= min_probability and tilt > 5.0:
            keep.append((T[:3, :3], p))
    keep = keep[:max_poses]
    if not keep:
        return np.zeros((0, 3, 3)), np.zeros(0)
    rotations, probs = zip(*keep)
    return np.array(rotations), np.array(probs)


def random_table_pose(
    obj: SimObject,
    rng: np.random.Generator,
    cell_config: CellConfig | None = None,
    tip_probability: float = 0.0,
    xy_offset: float = XY_OFFSET,
) -> np.ndarray:
    """T_world_object of a stable resting pose on the table top (z = 0), centred between the arms.

    The object stands upright (as built) with a random yaw; with `tip_probability` it rests
    instead on another stable face (`stable_orientations`, drawn by their probability).
    Its footprint centre lies within `xy_offset` [m] of the cell origin; the yaw is redrawn
    until the footprint fits the workspace in x and y (the arms' common reach) with
    `WORKSPACE_CLEARANCE` to spare, the centre moved as little as that takes (beyond
    `xy_offset` only where it must); else the yaw with the most margin is used. The
    lowest point of the mesh touches z = 0 exactly.
    """
    if not 0.0 <= tip_probability <= 1.0:
        raise ObjectError(f"tip_probability must be within [0, 1], got {tip_probability!r}")
    if not xy_offset >= 0.0:
        raise ObjectError(f"xy_offset must be >= 0 [m], got {xy_offset!r}")
    config = cell_config if cell_config is not None else load_cell_config()
    R_base = np.eye(3)
    if tip_probability > 0 and rng.random() < tip_probability:
        rotations, probs = stable_orientations(obj)
        if len(rotations):
            R_base = rotations[rng.choice(len(rotations), p=probs / probs.sum())]
    hull_vertices = obj.mesh.convex_hull.vertices  # (V, 3) object frame
    lo_ws, hi_ws = config.workspace.min[:2], config.workspace.max[:2]
    offset = rng.uniform(-xy_offset, xy_offset, size=2)
    best_T, best_margin = None, -np.inf
    for _ in range(YAW_TRIES):
        R = yaw_rotation(rng.uniform(-np.pi, np.pi)) @ R_base
        v = hull_vertices @ R.T  # (V, 3) rotated into world axes
        lo, hi = v.min(axis=0), v.max(axis=0)
        T = np.eye(4)
        T[:3, :3] = R
        middle = (lo[:2] + hi[:2]) / 2
        T[:2, 3] = _fitting_centre(offset, lo[:2] - middle, hi[:2] - middle, lo_ws, hi_ws, xy_offset) - middle
        T[2, 3] = -lo[2]
        margin = min(np.min(lo[:2] + T[:2, 3] - lo_ws), np.min(hi_ws - (hi[:2] + T[:2, 3])))
        if margin >= WORKSPACE_CLEARANCE - 1e-12:
            return T
        if margin > best_margin:
            best_T, best_margin = T, margin
    return best_T


def _fitting_centre(
    centre: np.ndarray, lo: np.ndarray, hi: np.ndarray, lo_ws: np.ndarray, hi_ws: np.ndarray, xy_offset: float
) -> np.ndarray:
    """The footprint centre (2,) nearest `centre` that keeps the footprint (`lo`, `hi` (2,)
    about its centre) `WORKSPACE_CLEARANCE` inside the workspace, per axis: within
    `xy_offset` of the origin where it can be, beyond it where only that fits; midway
    where the footprint is too wide for the clearance."""
    low, high = lo_ws + WORKSPACE_CLEARANCE - lo, hi_ws - WORKSPACE_CLEARANCE - hi
    fits = low <= high
    near = np.clip(np.clip(centre, -xy_offset, xy_offset), low, np.where(fits, high, low))
    return np.where(fits, near, (low + high) / 2)
