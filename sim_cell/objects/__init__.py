"""Procedural large objects and user mesh import."""

from sim_cell.objects.families import FAMILIES, MAX_MASS, SIZE_LIMITS, make_object
from sim_cell.objects.mesh_folder import SkippedMesh, load_mesh_folder, mesh_files, readable_mesh_files
from sim_cell.objects.mesh_import import MESH_SUFFIXES, load_mesh_object, mesh_object, read_mesh
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import SimObject, build_object

__all__ = [
    "FAMILIES",
    "MAX_MASS",
    "MESH_SUFFIXES",
    "SIZE_LIMITS",
    "Primitive",
    "SimObject",
    "SkippedMesh",
    "build_object",
    "load_mesh_folder",
    "load_mesh_object",
    "make_object",
    "mesh_files",
    "mesh_object",
    "read_mesh",
    "readable_mesh_files",
]
