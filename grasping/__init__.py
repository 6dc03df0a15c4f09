"""Grasp types, analytic grasp quality and sampling, and the BiGraspFormer network."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from grasping.candidates import GraspCandidates
from grasping.errors import GraspingError
from grasping.grasp import BimanualGrasp, Grasp

if TYPE_CHECKING:
    from grasping.predictor import GraspPredictor

__all__ = ["BimanualGrasp", "Grasp", "GraspCandidates", "GraspingError", "load_model"]


def load_model(path: str | Path | None = None, device: str = "cpu", views: int = 1) -> GraspPredictor:
    """`GraspPredictor` of a checkpoint (default: the shipped `small` weights).

    views: yaw turns of the cloud whose pairs are pooled (`grasping.predictor`).
    Imported lazily so that `import grasping` does not import torch.
    """
    from grasping.predictor import load_model as _load_model

    return _load_model(path, device, views=views)
