"""Grasp types, analytic grasp quality and sampling, and the BiGraspFormer network."""

from grasping.errors import GraspingError
from grasping.grasp import BimanualGrasp, Grasp

__all__ = ["BimanualGrasp", "Grasp", "GraspingError"]
