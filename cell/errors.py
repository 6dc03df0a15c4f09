"""Errors raised by `cell`."""


class CellError(Exception):
    """Root of every error raised by `cell`."""
