"""Errors raised by `cell`.

A camera's faults are `perception.errors.CameraError` (re-exported here): the camera
classes live in `perception`, and one class for one fault is what callers catch.
"""

from perception.errors import CameraError

__all__ = [
    "ArmFaultError",
    "CameraError",
    "CellError",
    "DeviceConnectionError",
    "DeviceNotConnectedError",
    "EvaluationError",
    "GripperFaultError",
    "HardwareConfigError",
    "RoutineError",
    "TrajectoryError",
]


class CellError(Exception):
    """Root of every error raised by `cell`."""


class HardwareConfigError(CellError):
    """A device configuration (or the cell file's `[hardware]` table) is malformed."""


class DeviceNotConnectedError(CellError):
    """A device was used before `connect()` or after `disconnect()`."""


class DeviceConnectionError(CellError):
    """A device could not be reached or stopped answering."""


class ReadOnlyDeviceError(CellError):
    """A command was sent to a device connected read-only (`cell run` without --execute)."""


class TrajectoryError(CellError):
    """A joint trajectory has the wrong shape, non-finite values or non-increasing times."""


class ArmFaultError(CellError):
    """An arm is in a protective stop, an emergency stop or another fault state."""


class GripperFaultError(CellError):
    """A gripper reports a fault or did not activate."""


class RoutineError(CellError):
    """The pick-lift routine was set up wrongly (missing device, bad option)."""


class EvaluationError(CellError):
    """The benchmark (`cell eval`) was asked for unknown methods, conditions or objects."""
