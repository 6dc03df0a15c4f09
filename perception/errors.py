"""Errors raised by `perception`."""


class PerceptionError(Exception):
    """Root of every error raised by `perception`."""


class CaptureError(PerceptionError):
    """A capture folder or camera file is missing, unreadable or inconsistent."""


class CloudFileError(PerceptionError):
    """A point-cloud file is missing, of an unknown format, unreadable, truncated, or holds unusable points."""


class CameraError(PerceptionError):
    """A depth camera cannot be opened, configured or read (pyk4a or the device missing, a bad
    setting, no frame in time, an empty frame). The one camera error: `cell` raises it too."""


class RegistrationError(PerceptionError):
    """The frames cannot be turned into one object cloud; nothing downstream should run."""


class TablePlaneError(RegistrationError):
    """No table plane, or one that is not horizontal near z = 0 (calibration far off?)."""


class NoObjectError(RegistrationError):
    """Nothing stands on the table inside the workspace box."""


class MultipleObjectsError(RegistrationError):
    """Several separate large clusters stand on the table; the cell lifts one object at a time."""


class ObjectOutsideWorkspaceError(RegistrationError):
    """The object reaches the border of the workspace box, so its cloud would be cut."""


class IcpConvergenceError(RegistrationError):
    """ICP between the two cameras did not converge: calibration too far off, or too little overlap."""


class CalibrationError(PerceptionError):
    """Calibration input is unusable (too few views, a bad board) or its result is too poor to write."""
