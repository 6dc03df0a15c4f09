"""Errors raised by `sim_cell`."""


class SimCellError(Exception):
    """Root of every error raised by `sim_cell`."""


class ObjectError(SimCellError):
    """An object family, parameter or user mesh cannot be used."""


class TrialError(SimCellError):
    """A grasp trial cannot be set up: bad parameters, condition, pair or object model."""


class DiversityError(SimCellError):
    """Diversity inputs are malformed (points, poses, widths)."""


class SceneError(SimCellError):
    """A scene handed to a simulated camera cannot be rendered (empty or non-finite meshes)."""
