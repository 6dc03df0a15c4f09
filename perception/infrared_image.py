"""One infrared (or grey colour) image in a depth camera's geometry, for target detection."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.errors import CaptureError
from perception.frame import CameraIntrinsics


@dataclass(frozen=True)
class InfraredImage:
    """An (H, W) image of the depth camera's active infrared (brightness, any unit).

    A time-of-flight camera's infrared image is taken by the depth sensor itself, so it
    shares the depth image's intrinsics and extrinsic: a target located in it locates the
    depth camera. image: (H, W) float32; intrinsics: the depth camera's; camera_name;
    timestamp [s].
    """

    image: np.ndarray
    intrinsics: CameraIntrinsics
    camera_name: str
    timestamp: float = 0.0

    def __post_init__(self) -> None:
        image = np.asarray(self.image, dtype=np.float32)
        expected = (self.intrinsics.height, self.intrinsics.width)
        if image.shape != expected:
            raise CaptureError(
                f"camera {self.camera_name!r}: infrared image is {image.shape[::-1]} (W x H) "
                f"but its intrinsics say {expected[::-1]}"
            )
        object.__setattr__(self, "image", image)

    def as_uint8(self) -> np.ndarray:
        """(H, W) uint8, scaled so the 99.5th percentile is white (what a detector wants)."""
        top = float(np.percentile(self.image, 99.5))
        scale = 255.0 / top if top > 0 else 1.0
        return np.clip(self.image * scale, 0, 255).astype(np.uint8)
