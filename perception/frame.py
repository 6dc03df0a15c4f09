"""One depth frame from one camera, with everything needed to put it in the cell frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.errors import CaptureError


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of a depth image [px], with optional Brown-Conrady distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: np.ndarray | None = None  # (k1, k2, p1, p2[, k3, k4, k5, k6]) or None

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Frame:
    """A depth image and its camera.

    depth: (H, W) float32 depth along the optical axis [m]; invalid pixels are 0.
    T_world_camera: (4, 4) camera pose in the cell frame (OpenCV axes: z forward, y down).
    color: optional (H, W, 3) uint8.
    timestamp: [s]; camera_name: which camera took it.
    """

    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray
    camera_name: str
    timestamp: float = 0.0
    color: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth, dtype=np.float32)
        expected = (self.intrinsics.height, self.intrinsics.width)
        if depth.shape != expected:
            raise CaptureError(
                f"camera {self.camera_name!r}: depth image is {depth.shape[::-1]} (W x H) "
                f"but its intrinsics say {expected[::-1]}"
            )
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
        object.__setattr__(self, "depth", depth)
        T = np.asarray(self.T_world_camera, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CaptureError(f"camera {self.camera_name!r}: T_world_camera must be a finite (4, 4) matrix")
        object.__setattr__(self, "T_world_camera", T)
        if self.color is not None and np.asarray(self.color).shape[:2] != expected:
            raise CaptureError(f"camera {self.camera_name!r}: colour image size differs from the depth image")

    @property
    def valid(self) -> np.ndarray:
        """(H, W) mask of pixels with a depth reading."""
        return self.depth > 0
