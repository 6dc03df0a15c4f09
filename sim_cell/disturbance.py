"""Where the disturbance cube of a grasp trial is aimed: a point on the object's top surface.

The cube must land on the object, not next to it: the bounding-box centre of a picture
frame, a ladder or a chair seen from above is often empty space. So vertical rays are
cast down at the object (in the world frame, as it rests on the table) on a grid finer
than the cube; each hit is a candidate, scored by how much of the cube's footprint
around it lies over the object (the fraction of the grid rays within the footprint that
hit). The aim is the best-supported hit, ties (within 10 % of the best support) going to
the hit nearest the centroid of the object's top view, so that the cube lands near the
middle of what it can land on.

A trial's grippers stand on the object too, and a cube that lands on a gripper's
housing never touches the object: so the candidates come ranked (`cube_aim_points`),
and a trial takes the first whose column the pair's grippers leave free
(`clear_of_grippers`).
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from grasping.gripper_collision import gripper_boxes
from sim_cell.errors import TrialError

MAX_GRID = 96  # rays per side at most (a 1.2 m object: 12.5 mm spacing)
SUPPORT_TIE = 0.9  # hits with at least this share of the best support are ties


def top_surface_grid(mesh_world: trimesh.Trimesh, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertical rays cast down at the mesh on an xy grid of about `spacing` [m] over its footprint.

    Returns:
        xs (nx,), ys (ny,) [m], the grid's coordinates, and z (nx, ny) [m] of each ray's
        first hit (NaN where it missed).
    """
    lo, hi = np.asarray(mesh_world.bounds, dtype=np.float64)
    n = np.clip(np.ceil((hi[:2] - lo[:2]) / spacing).astype(int) + 1, 2, MAX_GRID)
    xs, ys = np.linspace(lo[0], hi[0], n[0]), np.linspace(lo[1], hi[1], n[1])
    xy = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
    origins = np.column_stack([xy, np.full(len(xy), hi[2] + 1.0)])
    directions = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.asarray(mesh_world.vertices, np.float32)),
        o3d.core.Tensor(np.asarray(mesh_world.faces, np.uint32)),
    )
    t_hit = scene.cast_rays(o3d.core.Tensor(np.hstack([origins, directions]).astype(np.float32)))["t_hit"].numpy()
    z = np.where(np.isfinite(t_hit), origins[:, 2] - t_hit, np.nan)
    return xs, ys, z.reshape(n[0], n[1])


def _window_share(mask: np.ndarray, rx: int, ry: int) -> np.ndarray:
    """Share of True cells of `mask` (nx, ny) in the window of half-size (rx, ry) cells around each cell."""

    def box_sum(a: np.ndarray) -> np.ndarray:
        c = np.pad(np.cumsum(np.cumsum(a, axis=0), axis=1), ((1, 0), (1, 0)))
        nx, ny = a.shape
        i0, i1 = np.clip(np.arange(nx) - rx, 0, nx), np.clip(np.arange(nx) + rx + 1, 0, nx)
        j0, j1 = np.clip(np.arange(ny) - ry, 0, ny), np.clip(np.arange(ny) + ry + 1, 0, ny)
        return c[i1][:, j1] - c[i0][:, j1] - c[i1][:, j0] + c[i0][:, j0]

    return box_sum(mask.astype(np.float64)) / box_sum(np.ones(mask.shape))


def cube_aim_points(mesh_world: trimesh.Trimesh, cube_size: float, max_points: int = 256) -> np.ndarray:
    """(K, 3) [m] world points on the object's top surface to drop a cube of edge `cube_size` on,
    the preferred first (module doc); K <= `max_points`.

    mesh_world: the object's mesh as it rests on the table (world frame).
    """
    if not (np.isfinite(cube_size) and cube_size > 0):
        raise TrialError(f"cube size {cube_size!r} m must be a positive length")
    xs, ys, z = top_surface_grid(mesh_world, cube_size / 4)
    hit = np.isfinite(z)
    if not hit.any():
        raise TrialError("no vertical ray hits the object: its mesh has no top surface to drop the cube on")
    half = cube_size / 2
    rx = int(half / max(xs[1] - xs[0], 1e-9))
    ry = int(half / max(ys[1] - ys[0], 1e-9))
    support = _window_share(hit, rx, ry)[hit]
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    points = np.column_stack([X[hit], Y[hit], z[hit]])
    distance = np.hypot(*(points[:, :2] - points[:, :2].mean(axis=0)).T)
    tied = support >= SUPPORT_TIE * support.max()
    order = np.lexsort((distance, -np.where(tied, np.inf, support)))  # ties by distance, then by support
    return points[order[:max_points]]


def cube_aim_point(mesh_world: trimesh.Trimesh, cube_size: float) -> np.ndarray:
    """(3,) [m] the preferred aim point of `cube_aim_points`."""
    return cube_aim_points(mesh_world, cube_size, 1)[0]


def clear_of_grippers(aims: np.ndarray, T_world_grasps: np.ndarray, widths: np.ndarray, cube_size: float) -> np.ndarray:
    """(K,) bool: which aim points (K, 3) [m] a cube of edge `cube_size` can fall onto past the grippers.

    A gripper blocks an aim when one of its collision boxes (bounding sphere) reaches
    above the aim point and comes within the cube's half diagonal of its vertical line.
    T_world_grasps: (G, 4, 4) poses, widths: (G,) [m].
    """
    centres, halves = gripper_boxes(widths)  # (G, 5, 3) grasp frame
    T = np.asarray(T_world_grasps, dtype=np.float64).reshape(-1, 4, 4)
    world = (np.einsum("gij,gbj->gbi", T[:, :3, :3], centres) + T[:, None, :3, 3]).reshape(-1, 3)  # (B, 3)
    radius = np.linalg.norm(halves, axis=-1).reshape(-1)  # (B,)
    above = world[None, :, 2] + radius[None] > aims[:, None, 2]  # (K, B)
    near = np.hypot(*(aims[:, None, :2] - world[None, :, :2]).transpose(2, 0, 1)) < radius[None] + cube_size / np.sqrt(
        2
    )
    return ~(above & near).any(axis=1)
