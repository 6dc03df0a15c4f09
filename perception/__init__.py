"""Camera frames, their on-disk format, and two-camera object cloud registration."""

from perception.errors import CaptureError, PerceptionError
from perception.frame import CameraIntrinsics, Frame

__all__ = ["CameraIntrinsics", "CaptureError", "Frame", "PerceptionError"]
