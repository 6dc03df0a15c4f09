"""Procedural large objects and user mesh import."""

from sim_cell.objects.families import FAMILIES, MAX_MASS, SIZE_LIMITS, make_object
from sim_cell.objects.mesh_import import load_mesh_object, mesh_object
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import SimObject, build_object

__all__ = [
    "FAMILIES",
    "MAX_MASS",
    "SIZE_LIMITS",
    "Primitive",
    "SimObject",
    "build_object",
    "load_mesh_object",
    "make_object",
    "mesh_object",
]
