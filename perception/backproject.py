"""Depth image -> 3D points: pixel rays (undistorted), camera frame, cell frame, workspace crop.

All per-pixel work is vectorised. The unit-depth ray of every pixel depends only on the
intrinsics, so it is computed once per camera model and cached.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from perception.errors import CaptureError
from perception.frame import CameraIntrinsics, Frame

_UNDISTORT_ITERATIONS = 20


def _distort(x: np.ndarray, y: np.ndarray, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV / Brown-Conrady rational model applied to normalised coordinates."""
    k = np.zeros(8)
    k[: min(8, len(coefficients))] = coefficients[:8]
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    r2 = x * x + y * y
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def undistort_normalised(xd: np.ndarray, yd: np.ndarray, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Invert `_distort` by fixed-point iteration (as OpenCV's undistortPoints does).

    xd, yd: distorted normalised image coordinates ((u - cx) / fx, (v - cy) / fy).
    Returns the undistorted normalised coordinates (x / z, y / z).
    """
    x, y = xd.copy(), yd.copy()
    for _ in range(_UNDISTORT_ITERATIONS):
        xe, ye = _distort(x, y, coefficients)
        x, y = x + (xd - xe), y + (yd - ye)
    return x, y


@lru_cache(maxsize=8)
def _cached_rays(
    width: int, height: int, fx: float, fy: float, cx: float, cy: float, distortion: tuple[float, ...] | None
) -> np.ndarray:
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    x, y = (u - cx) / fx, (v - cy) / fy
    if distortion is not None and np.any(np.asarray(distortion) != 0):
        x, y = undistort_normalised(x, y, np.asarray(distortion, dtype=np.float64))
    rays = np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3)  # (H*W, 3), z = 1
    rays.flags.writeable = False
    return rays


def pixel_rays(intrinsics: CameraIntrinsics) -> np.ndarray:
    """(H*W, 3) ray of each pixel (row-major) in the camera frame, scaled to z = 1 (OpenCV axes)."""
    distortion = None
    if intrinsics.distortion is not None:
        distortion = tuple(float(c) for c in np.asarray(intrinsics.distortion).ravel())
    return _cached_rays(
        intrinsics.width,
        intrinsics.height,
        float(intrinsics.fx),
        float(intrinsics.fy),
        float(intrinsics.cx),
        float(intrinsics.cy),
        distortion,
    )


def camera_points(frame: Frame, stride: int = 1) -> np.ndarray:
    """(M, 3) points of the valid pixels in the camera frame [m] (depth is along the optical axis).

    stride: use every `stride`-th pixel along rows and columns (1 = all).
    """
    if not isinstance(stride, int) or stride < 1:
        raise CaptureError(f"pixel stride must be a positive integer, got {stride!r}")
    depth = frame.depth
    if stride == 1:
        flat = depth.reshape(-1)
        valid = np.flatnonzero(flat > 0)
    else:
        rows = np.arange(0, depth.shape[0], stride)
        cols = np.arange(0, depth.shape[1], stride)
        pixel = (rows[:, None] * depth.shape[1] + cols[None, :]).reshape(-1)  # (K,) row-major
        flat = depth.reshape(-1)
        valid = pixel[flat[pixel] > 0]
    if valid.size == 0:
        if not np.any(depth > 0):
            raise CaptureError(f"camera {frame.camera_name!r}: depth image has no valid pixel (all zero)")
        return np.zeros((0, 3))
    return pixel_rays(frame.intrinsics)[valid] * flat[valid, None]


def world_points(frame: Frame, T_correction: np.ndarray | None = None, stride: int = 1) -> np.ndarray:
    """(M, 3) points of the valid pixels in the cell frame [m].

    T_correction: optional (4, 4) world-frame correction applied after T_world_camera.
    """
    T = frame.T_world_camera if T_correction is None else T_correction @ frame.T_world_camera
    p_camera = camera_points(frame, stride)
    return p_camera @ T[:3, :3].T + T[:3, 3]


def crop_to_box(points: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> np.ndarray:
    """The (K, 3) subset of `points` inside the axis-aligned box [box_min, box_max] [m]."""
    inside = np.all((points >= box_min) & (points <= box_max), axis=1)
    return points[inside]


def workspace_points(
    frame: Frame,
    workspace_min: np.ndarray,
    workspace_max: np.ndarray,
    T_correction: np.ndarray | None = None,
    stride: int = 1,
) -> np.ndarray:
    """Back-project `frame` into the cell frame and keep what lies in the workspace box, (K, 3) [m]."""
    return crop_to_box(world_points(frame, T_correction, stride), workspace_min, workspace_max)
