"""Rigid transforms: poses, their inverse, rotations about z, rotation vectors.

The bottom of the package order: pure numpy, imports none of ours, so every package
(perception included) may use it.
"""

from spatial.transforms import inverse, pose, rotation_vector, yaw_rotation

__all__ = ["inverse", "pose", "rotation_vector", "yaw_rotation"]
