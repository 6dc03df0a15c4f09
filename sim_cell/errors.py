"""Errors raised by `sim_cell`."""


class SimCellError(Exception):
    """Root of every error raised by `sim_cell`."""


class ObjectError(SimCellError):
    """An object family, parameter or user mesh cannot be used."""
