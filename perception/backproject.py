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


def valid_pixels(frame: Frame, stride: int = 1) -> np.ndarray:
    """Flat (row-major) indices of the valid pixels, every `stride`-th row and column (1 = all)."""
    if not isinstance(stride, int) or stride < 1:
        raise CaptureError(f"pixel stride must be a positive integer, got {stride!r}")
    flat = frame.depth.reshape(-1)
    if stride == 1:
        pixels = np.flatnonzero(flat > 0)
    else:
        h, w = frame.depth.shape
        grid = (np.arange(0, h, stride)[:, None] * w + np.arange(0, w, stride)[None, :]).reshape(-1)
        pixels = grid[flat[grid] > 0]
    if pixels.size == 0 and not np.any(flat > 0):
        raise CaptureError(f"camera {frame.camera_name!r}: depth image has no valid pixel (all zero)")
    return pixels


def camera_points(frame: Frame, stride: int = 1, pixels: np.ndarray | None = None) -> np.ndarray:
    """(M, 3) points of the valid pixels in the camera frame [m] (depth is along the optical axis).

    stride: use every `stride`-th pixel along rows and columns; pixels: or these flat indices.
    """
    if pixels is None:
        pixels = valid_pixels(frame, stride)
    return pixel_rays(frame.intrinsics)[pixels] * frame.depth.reshape(-1)[pixels, None]


def world_points(frame: Frame, T_correction: np.ndarray | None = None, stride: int = 1) -> np.ndarray:
    """(M, 3) points of the valid pixels in the cell frame [m].

    T_correction: optional (4, 4) world-frame correction applied after T_world_camera.
    """
    T = frame.T_world_camera if T_correction is None else T_correction @ frame.T_world_camera
    p_camera = camera_points(frame, stride)
    return p_camera @ T[:3, :3].T + T[:3, 3]


def project(points_world: np.ndarray, frame: Frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) [px] and depth z [m] of (N, 3) cell-frame points in `frame`'s camera.

    Applies the camera's distortion, if any. Points behind the camera get z <= 0.
    """
    T = frame.T_world_camera
    p = (points_world - T[:3, 3]) @ T[:3, :3]  # (N, 3) camera frame
    z = p[:, 2]
    safe = np.where(z > 1e-9, z, 1e-9)
    x, y = p[:, 0] / safe, p[:, 1] / safe
    K = frame.intrinsics
    if K.distortion is not None and np.any(np.asarray(K.distortion) != 0):
        x, y = _distort(x, y, np.asarray(K.distortion, dtype=np.float64).ravel())
    return K.fx * x + K.cx, K.fy * y + K.cy, z


def crop_to_box(points: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> np.ndarray:
    """The (K, 3) subset of `points` inside the axis-aligned box [box_min, box_max] [m]."""
    inside = np.all((points >= box_min) & (points <= box_max), axis=1)
    return points[inside]


def workspace_points(
    frame: Frame, workspace_min: np.ndarray, workspace_max: np.ndarray, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Back-project `frame` into the cell frame and keep what lies in the workspace box.

    Returns the (K, 3) points [m] and their (K,) flat pixel indices.
    """
    pixels = valid_pixels(frame, stride)
    T = frame.T_world_camera
    points = camera_points(frame, pixels=pixels) @ T[:3, :3].T + T[:3, 3]
    inside = np.all((points >= workspace_min) & (points <= workspace_max), axis=1)
    return points[inside], pixels[inside]
