"""Training-time depth-camera errors, so the network does not learn one sensor model.

The dataset's clouds come from one simulated Kinect noise model. Real time-of-flight
cameras add errors it lacks (Azure Kinect datasheet and published evaluations: a
systematic depth error of up to ~11 mm within 3.5 m, a few-per-mille scale error that
differs between units, and "flying pixels" mixed between foreground and background at
depth edges). Each sample draws, per camera, a depth scale and offset error applied
along the camera's rays, and moves a random few percent of the points along their rays
as flying pixels. A point moved off the surface is no longer a place to grasp: its
labels say so (`surface_moved`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass(frozen=True)
class CameraErrorConfig:
    """Ranges of the per-sample errors (uniform draws, symmetric about 0).

    max_scale: relative depth scale error per camera (0.004 = 4 mm per metre).
    max_offset: [m] depth offset per camera.
    max_flying_fraction: largest fraction of points turned into flying pixels.
    max_flying_shift: [m] largest shift of a flying pixel along its ray.
    """

    max_scale: float = 0.004
    max_offset: float = 0.006
    max_flying_fraction: float = 0.03
    max_flying_shift: float = 0.08


NO_CAMERA_ERRORS = CameraErrorConfig(0.0, 0.0, 0.0, 0.0)
OFF_SURFACE = 0.005  # [m] a point moved farther than this along its ray is not on the surface


class CameraErrors(NamedTuple):
    """points (N, 3) with the errors applied; surface_moved (N,) bool, which points left
    the surface (by more than `OFF_SURFACE`)."""

    points: np.ndarray
    surface_moved: np.ndarray


def apply_camera_errors(
    points: np.ndarray,
    camera: np.ndarray | None,
    camera_positions: np.ndarray | None,
    config: CameraErrorConfig,
    rng: np.random.Generator,
) -> CameraErrors:
    """Depth errors on world-frame points (N, 3) seen by cameras `camera` (N,) at
    `camera_positions` (C, 3) [m]; without camera information the points are unchanged."""
    points = np.asarray(points, dtype=np.float64)
    moved = np.zeros(len(points), bool)
    if camera is None or camera_positions is None or len(points) == 0:
        return CameraErrors(points, moved)
    origins = np.asarray(camera_positions, dtype=np.float64)[camera]  # (N, 3)
    rays = points - origins
    depth = np.linalg.norm(rays, axis=1)
    rays = rays / np.maximum(depth, 1e-9)[:, None]
    n_cameras = len(camera_positions)
    scale = rng.uniform(-config.max_scale, config.max_scale, n_cameras)[camera]
    offset = rng.uniform(-config.max_offset, config.max_offset, n_cameras)[camera]
    shift = depth * scale + offset
    flying = rng.random(len(points)) < rng.uniform(0.0, config.max_flying_fraction)
    shift[flying] += rng.uniform(-config.max_flying_shift, config.max_flying_shift, int(flying.sum()))
    moved = flying & (np.abs(shift - (depth * scale + offset)) > OFF_SURFACE)
    return CameraErrors(points + shift[:, None] * rays, moved)
