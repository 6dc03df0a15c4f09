"""Errors raised by `planning`."""


class PlanningError(Exception):
    """Root of every error raised by `planning`."""


class UnreachableError(PlanningError):
    """No inverse-kinematics solution exists for a pose within the joint limits."""


class NoFeasiblePairError(PlanningError):
    """No bimanual grasp pair could be planned; `reasons` says why each one failed."""

    def __init__(self, message: str, reasons: list[str] | None = None):
        super().__init__(message)
        self.reasons = reasons or []


class PlanValidationError(PlanningError):
    """A plan violates a joint, velocity, acceleration, collision or table limit."""
