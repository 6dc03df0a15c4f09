"""A depth camera's calibrated distance error, and the frame with it removed.

A time-of-flight camera reads each pixel's radial distance with a device-specific scale
and offset error: measured = scale * true + offset [m]. `cell calibrate` measures both on
its board (`perception.calibration.depth_bias`) and writes them to the cell file; frames
are corrected with them before registration.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from perception.backproject import pixel_rays
from perception.errors import CaptureError
from perception.frame import Frame


@dataclass(frozen=True)
class DepthCorrection:
    """measured radial distance = scale * true + offset; scale [1], offset [m]."""

    scale: float = 1.0
    offset: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and 0.9 < self.scale < 1.1) or not (
            np.isfinite(self.offset) and abs(self.offset) < 0.1
        ):
            raise CaptureError(
                f"depth correction scale {self.scale!r} must lie in (0.9, 1.1) and offset {self.offset!r} m within 0.1 m"
            )

    @property
    def is_identity(self) -> bool:
        return self.scale == 1.0 and self.offset == 0.0

    def apply(self, frame: Frame) -> Frame:
        """`frame` with its depth corrected (invalid pixels stay 0)."""
        if self.is_identity:
            return frame
        ray_length = np.linalg.norm(pixel_rays(frame.intrinsics), axis=1).reshape(frame.depth.shape)  # per unit depth
        depth = frame.depth.astype(np.float64)
        corrected = (depth - self.offset / ray_length) / self.scale
        return replace(frame, depth=np.where(depth > 0, np.maximum(corrected, 0.0), 0.0).astype(np.float32))

    def summary(self) -> dict:
        return {"scale": self.scale, "offset_mm": self.offset * 1000.0}
