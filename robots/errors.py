"""Errors raised by the robot and cell models."""


class RobotsError(Exception):
    """Root of every error raised by `robots`."""


class CellConfigError(RobotsError):
    """A cell description file is missing, malformed, or has a wrong or unknown field."""


class GripperWidthError(RobotsError):
    """A gripper opening outside the stroke of the gripper was asked for."""


class JointVectorError(RobotsError):
    """A joint vector has the wrong shape or holds non-finite values."""


class GripperForceError(RobotsError):
    """A grip force outside the gripper's force range was asked for."""
