"""Errors raised by `perception`."""


class PerceptionError(Exception):
    """Root of every error raised by `perception`."""


class CaptureError(PerceptionError):
    """A capture folder or camera file is missing, unreadable or inconsistent."""
