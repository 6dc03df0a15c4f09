"""Errors raised by `grasping`."""


class GraspingError(Exception):
    """Root of every error raised by `grasping`."""


class InvalidGraspError(GraspingError):
    """A grasp pose or width is malformed (not a rigid transform, width outside the stroke)."""


class InvalidCloudError(GraspingError):
    """A point cloud cannot be used: empty, NaN, too few points, or of an implausible size."""


class MeshError(GraspingError):
    """A mesh cannot be used for grasp analysis (empty, open, degenerate)."""


class DatasetError(GraspingError):
    """A dataset file or folder is missing, unreadable, or lacks a required key."""


class CheckpointError(GraspingError):
    """A model checkpoint is missing, unreadable, or does not fit the model."""


class BaselineError(GraspingError):
    """A pairing baseline was asked for something it cannot do (unknown method, bad input)."""
