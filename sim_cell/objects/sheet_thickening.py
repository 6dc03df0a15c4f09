"""Thicken an open surface (a sheet) into a closed solid: the level set |d| = t/2 by marching cubes.

A surface that has no inside (a single-sided crate, a flat picture frame, a mesh whose
shells are broken beyond filling) becomes the solid of all points within `half_thickness`
of it: walls of thickness 2 * half_thickness centred on the sheet, rounded at its free
edges. The unsigned distance comes from Open3D's raycasting scene (exact, vectorised); the
surface from scikit-image's marching cubes, which is closed when the grid is padded.

To keep the grid cheap, exact distances are computed only in a narrow band: a coarse grid
(`COARSE` times the pitch) proves every other fine cell outside (the distance is
1-Lipschitz: a coarse corner farther than the cell diagonal from the band leaves the whole
cell outside).
"""

from __future__ import annotations

import numpy as np
import trimesh
from skimage.measure import marching_cubes

COARSE = 4  # coarse grid pitch / fine pitch


def _distance_scene(mesh: trimesh.Trimesh):
    import open3d as o3d  # open3d loads only for the meshes that need thickening

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)), o3d.core.Tensor(np.asarray(mesh.faces, np.uint32))
    )
    return scene


def _distances(scene, points: np.ndarray) -> np.ndarray:
    import open3d as o3d

    if len(points) == 0:
        return np.zeros(0, np.float32)
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy()


def _grid(lo: np.ndarray, shape: tuple[int, int, int], pitch: float) -> np.ndarray:
    axes = [lo[i] + pitch * np.arange(shape[i], dtype=np.float32) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def thickness_field(mesh: trimesh.Trimesh, half_thickness: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """(field (X, Y, Z) = distance - half_thickness [m], grid origin (3,)) around `mesh`, padded.

    Exact within a narrow band of the surface; elsewhere a positive value that only
    carries the (correct) sign.
    """
    scene = _distance_scene(mesh)
    margin = half_thickness + 2 * COARSE * pitch
    lo = np.asarray(mesh.bounds[0], np.float64) - margin
    n_coarse = np.ceil((mesh.bounds[1] + margin - lo) / (COARSE * pitch)).astype(int) + 1
    coarse = _distances(scene, _grid(lo, tuple(n_coarse), COARSE * pitch)).reshape(tuple(n_coarse)) - half_thickness
    # A coarse cell is certainly outside when one of its corners is farther than its diagonal.
    diagonal = COARSE * pitch * np.sqrt(3.0)
    corners_max = np.maximum.reduce(
        [coarse[i : i + n_coarse[0] - 1, j : j + n_coarse[1] - 1, k : k + n_coarse[2] - 1]
         for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )  # fmt: skip
    band_cells = corners_max <= diagonal  # (Xc-1, Yc-1, Zc-1)
    n_fine = tuple(int(COARSE * (c - 1) + 1) for c in n_coarse)
    index = [np.minimum(np.arange(n) // COARSE, c - 2) for n, c in zip(n_fine, n_coarse)]
    band = band_cells[np.ix_(*index)]
    field = np.full(n_fine, COARSE * pitch, dtype=np.float32)  # outside: any positive value
    points = _grid(lo, n_fine, pitch).reshape(n_fine + (3,))
    field[band] = _distances(scene, points[band]) - half_thickness
    return field, lo


def thicken(mesh: trimesh.Trimesh, half_thickness: float, pitch: float) -> trimesh.Trimesh:
    """The closed solid of points within `half_thickness` [m] of `mesh`, meshed at `pitch` [m].

    The result is watertight with outward normals (it may hold zero-area slivers); its
    surface lies within about pitch^2 / (8 half_thickness) of the exact offset where the
    sheet is smooth.
    """
    field, lo = thickness_field(mesh, half_thickness, pitch)
    vertices, faces, _, _ = marching_cubes(field, level=0.0, spacing=(pitch, pitch, pitch))
    # process=False: welding float-close vertices or dropping zero-area slivers would open it
    solid = trimesh.Trimesh(vertices.astype(np.float64) + lo, faces, process=False)
    if solid.volume < 0:
        solid.invert()
    return solid
