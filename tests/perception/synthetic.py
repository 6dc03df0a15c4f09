"""Synthetic depth frames for perception tests: boxes on the table, ray cast with Open3D.

Open3D's `RaycastingScene` runs on the CPU; a ray whose direction has unit z in the
camera frame returns its hit distance as depth along the optical axis, as a Kinect does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import open3d as o3d
from scipy.ndimage import maximum_filter, minimum_filter

from perception.frame import CameraIntrinsics, Frame
from robots.cell_config import CameraConfig, CellConfig, load_cell_config


def box_mesh(size: Sequence[float], T_world_box: np.ndarray) -> o3d.geometry.TriangleMesh:
    """A box of `size` (x, y, z) [m] whose bottom-face centre sits at T_world_box."""
    sx, sy, sz = size
    mesh = o3d.geometry.TriangleMesh.create_box(sx, sy, sz)
    mesh.translate((-sx / 2, -sy / 2, 0.0))
    mesh.transform(T_world_box)
    return mesh


def table_mesh(cell: CellConfig) -> o3d.geometry.TriangleMesh:
    T = np.eye(4)
    T[2, 3] = -cell.table.thickness
    return box_mesh((*cell.table.size, cell.table.thickness), T)


def yaw_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = (x, y, z)
    return T


def render_depth(
    meshes: Sequence[o3d.geometry.TriangleMesh],
    camera: CameraConfig,
    rng: np.random.Generator | None = None,
    noise_std: float = 0.0015,
    dropout: float = 0.01,
    invalidate_edges: bool = True,
) -> Frame:
    """Depth frame of `meshes` (cell frame) seen by `camera`, with Gaussian depth noise [m].

    invalidate_edges: drop mixed pixels, as a Kinect does: every pixel with a depth jump
    (> 2 % + 1 cm) or a pixel without return in its 3 x 3 neighbourhood.
    """
    scene = o3d.t.geometry.RaycastingScene()
    for mesh in meshes:
        scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    rays_camera = np.stack(
        [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones(u.shape)], axis=-1
    ).reshape(-1, 3)
    R, t = camera.T_world_camera[:3, :3], camera.T_world_camera[:3, 3]
    rays = np.concatenate([np.broadcast_to(t, rays_camera.shape), rays_camera @ R.T], axis=1)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    depth = hit["t_hit"].numpy().astype(np.float64)  # inf where nothing is hit
    depth[~np.isfinite(depth)] = 0.0
    lo, hi = camera.depth_range
    depth[(depth < lo) | (depth > hi)] = 0.0
    if invalidate_edges:
        image = depth.reshape(camera.height, camera.width)
        hit = image > 0
        high = maximum_filter(np.where(hit, image, np.inf), size=3, mode="nearest")
        low = minimum_filter(image, size=3, mode="nearest")
        jump = np.maximum(high - image, image - low) > 0.02 * image + 0.01
        depth[(hit & (~np.isfinite(high) | jump)).reshape(-1)] = 0.0
    if rng is not None:
        valid = depth > 0
        depth[valid] += rng.normal(0.0, noise_std, size=int(valid.sum())) * (depth[valid] / 1.5)
        depth[rng.random(depth.shape) < dropout] = 0.0
    intrinsics = CameraIntrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
    return Frame(
        depth=depth.reshape(camera.height, camera.width).astype(np.float32),
        intrinsics=intrinsics,
        T_world_camera=camera.T_world_camera,
        camera_name=camera.name,
        timestamp=0.0,
    )


def render_scene(
    boxes: Sequence[tuple[Sequence[float], np.ndarray]],
    cell: CellConfig | None = None,
    rng: np.random.Generator | None = None,
    scale: int = 1,
) -> list[Frame]:
    """Both cameras' frames of boxes (size, T_world_box) on the table.

    scale > 1 renders at 1/scale resolution (intrinsics scaled), for faster tests.
    """
    cell = cell or load_cell_config()
    meshes = [table_mesh(cell)] + [box_mesh(size, T) for size, T in boxes]
    frames = []
    for camera in cell.cameras:
        if scale > 1:
            camera = replace(
                camera,
                width=camera.width // scale,
                height=camera.height // scale,
                fx=camera.fx / scale,
                fy=camera.fy / scale,
                cx=camera.cx / scale,
                cy=camera.cy / scale,
            )
        frames.append(render_depth(meshes, camera, rng))
    return frames


def perturbation(translation: float, angle: float, rng: np.random.Generator) -> np.ndarray:
    """A cell-frame rigid error: rotation of `angle` [rad] about a random axis through the
    cell origin, then a shift of `translation` [m] in a random direction."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    T[:3, 3] = translation * direction
    return T


def with_pose_error(frame: Frame, T_error: np.ndarray) -> Frame:
    """The same frame with its extrinsic off by the cell-frame error T_error."""
    return replace(frame, T_world_camera=T_error @ frame.T_world_camera)


def residual_error(T_correction: np.ndarray, T_error: np.ndarray, pivot: np.ndarray) -> tuple[float, float]:
    """How far the correction is from undoing T_error: ([m] at `pivot`, [rad])."""
    T = T_correction @ T_error  # identity when the correction is exact
    moved = float(np.linalg.norm(T[:3, :3] @ pivot + T[:3, 3] - pivot))
    angle = float(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1.0, 1.0)))
    return moved, angle
