"""Each camera's depth scale and offset error, measured on the calibration board.

After the hand-eye solve the board's pose in each camera is known from the arm and the
solved extrinsics, not from depth; its flat face is a target of known distance at every
pixel. Over all views (different distances and tilts) the measured radial distance of
the face's pixels is fitted as scale * true + offset (robust: iterated, 3-sigma trimmed).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from perception.backproject import pixel_rays
from perception.calibration.charuco import CharucoBoardSpec, project_points
from perception.depth_correction import DepthCorrection
from perception.errors import CalibrationError
from perception.frame import Frame


class DepthBiasFit(NamedTuple):
    """The fitted correction, its 1-sigma (scale [1], offset [m]), the residual RMS [m] and pixels used."""

    correction: DepthCorrection
    std: tuple[float, float]
    rms: float
    n_pixels: int

    def summary(self) -> dict:
        return {
            **self.correction.summary(),
            "scale_std": self.std[0],
            "offset_std_mm": self.std[1] * 1000.0,
            "rms_mm": self.rms * 1000.0,
            "pixels": self.n_pixels,
        }


def board_face_samples(
    frame: Frame, T_camera_board: np.ndarray, spec: CharucoBoardSpec, margin: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """(true, measured) radial distances [m] of the valid pixels on the board's face,
    `margin` [m] inside its border (clear of mixed pixels at its edge)."""
    w, h = spec.size
    outline = np.array(
        [[margin, margin, 0], [w - margin, margin, 0], [w - margin, h - margin, 0], [margin, h - margin, 0]]
    )
    corners_camera = outline @ T_camera_board[:3, :3].T + T_camera_board[:3, 3]
    if np.any(corners_camera[:, 2] <= 0):
        return np.zeros(0), np.zeros(0)
    uv = project_points(corners_camera, frame.intrinsics)
    height, width = frame.depth.shape
    u0, v0 = np.clip(np.floor(uv.min(axis=0)).astype(int), 0, [width - 1, height - 1])
    u1, v1 = np.clip(np.ceil(uv.max(axis=0)).astype(int), 0, [width - 1, height - 1])
    if u1 <= u0 or v1 <= v0:
        return np.zeros(0), np.zeros(0)
    u, v = np.meshgrid(np.arange(u0, u1 + 1), np.arange(v0, v1 + 1))
    u, v = u.ravel(), v.ravel()
    inside = _inside_polygon(np.stack([u, v], axis=1).astype(float), uv)
    pixels = v[inside] * width + u[inside]
    measured_depth = frame.depth.reshape(-1)[pixels]
    pixels, measured_depth = pixels[measured_depth > 0], measured_depth[measured_depth > 0]
    rays = pixel_rays(frame.intrinsics)[pixels]  # (K, 3), z = 1
    normal, point = T_camera_board[:3, 2], T_camera_board[:3, 3]
    true_depth = (normal @ point) / (rays @ normal)
    length = np.linalg.norm(rays, axis=1)
    return true_depth * length, measured_depth.astype(np.float64) * length


def _inside_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(N,) whether each (N, 2) point lies inside the convex (4, 2) polygon."""
    sign = None
    inside = np.ones(len(points), dtype=bool)
    for i in range(len(polygon)):
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        cross = (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0])
        s = np.sign(np.median(cross)) if sign is None else sign
        sign = s
        inside &= cross * s >= 0
    return inside


def fit_depth_bias(samples: Sequence[tuple[np.ndarray, np.ndarray]], min_pixels: int = 2000) -> DepthBiasFit:
    """Fit measured = scale * true + offset over (true, measured) sample arrays [m] of several views."""
    true = np.concatenate([s[0] for s in samples]) if samples else np.zeros(0)
    measured = np.concatenate([s[1] for s in samples]) if samples else np.zeros(0)
    if len(true) < min_pixels:
        raise CalibrationError(f"the board's face gave {len(true)} depth pixels; the depth fit needs {min_pixels}")
    if np.ptp(true) < 0.2:
        raise CalibrationError(
            f"the board was seen over {np.ptp(true) * 100:.0f} cm of distance only; scale and offset need at least 20 cm"
        )
    keep = np.ones(len(true), dtype=bool)
    for _ in range(4):
        A = np.stack([true[keep], np.ones(int(keep.sum()))], axis=1)
        (scale, offset), *_ = np.linalg.lstsq(A, measured[keep], rcond=None)
        residual = measured - (scale * true + offset)
        sigma = 1.4826 * np.median(np.abs(residual[keep]))
        keep = np.abs(residual) < 3.0 * max(sigma, 1e-4)
    A = np.stack([true[keep], np.ones(int(keep.sum()))], axis=1)
    (scale, offset), *_ = np.linalg.lstsq(A, measured[keep], rcond=None)
    residual = measured[keep] - A @ np.array([scale, offset])
    rms = float(np.sqrt(np.mean(residual**2)))
    covariance = np.linalg.inv(A.T @ A) * rms**2
    std = (float(np.sqrt(covariance[0, 0])), float(np.sqrt(covariance[1, 1])))
    return DepthBiasFit(DepthCorrection(float(scale), float(offset)), std, rms, int(keep.sum()))
