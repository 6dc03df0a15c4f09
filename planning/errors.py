"""Errors raised by `planning`."""

from __future__ import annotations

from planning.rejection import Rejection, RejectionCode


class PlanningError(Exception):
    """Root of every error raised by `planning`."""


class UnreachableError(PlanningError):
    """No inverse-kinematics solution exists for a pose within the joint limits."""


class NoFeasiblePairError(PlanningError):
    """No bimanual grasp pair could be planned; `rejections` says why each one failed."""

    def __init__(self, message: str, rejections: list[Rejection] | None = None):
        super().__init__(message)
        self.rejections: list[Rejection] = rejections or []


class PlanValidationError(PlanningError):
    """A plan violates a joint, velocity, acceleration, collision or table limit; `code`
    says which (`RejectionCode.INVALID_PLAN` unless it is a collision)."""

    def __init__(self, message: str, code: RejectionCode = RejectionCode.INVALID_PLAN):
        super().__init__(message)
        self.code = code


class MotionPlanningError(PlanningError):
    """No collision-free joint path was found (start/goal in collision, or out of time).

    `report` is the `CollisionReport` behind it when a configuration was in collision.
    """

    def __init__(self, message: str, report=None):
        super().__init__(message)
        self.report = report


class CartesianError(PlanningError):
    """A straight-line segment cannot be followed (no IK on the branch, or a singular jump)."""


class TrajectoryFileError(PlanningError):
    """A trajectory file cannot be written or read (wrong suffix, format, version or shape)."""
