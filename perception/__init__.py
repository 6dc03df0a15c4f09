"""Camera frames, their on-disk format, and two-camera object cloud registration.

Imports nothing from the other packages of the cell: the workspace box comes in as arrays.
Heavy modules (Open3D) load only with `perception.registration`.
"""

from perception.errors import (
    CalibrationError,
    CameraError,
    CaptureError,
    CloudFileError,
    IcpConvergenceError,
    MultipleObjectsError,
    NoObjectError,
    ObjectOutsideWorkspaceError,
    PerceptionError,
    RegistrationError,
    TablePlaneError,
)
from perception.frame import CameraIntrinsics, Frame

__all__ = [
    "CalibrationError",
    "CameraError",
    "CameraIntrinsics",
    "CaptureError",
    "CloudFileError",
    "Frame",
    "IcpConvergenceError",
    "MultipleObjectsError",
    "NoObjectError",
    "ObjectOutsideWorkspaceError",
    "PerceptionError",
    "RegistrationError",
    "TablePlaneError",
]
