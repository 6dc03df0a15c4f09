"""Simulated Azure Kinect depth cameras: CPU ray casting (Open3D) plus the NFOV noise model.

Each capture returns a `perception.frame.Frame`, so perception code reads simulated and
real frames alike. Rays go through the pixel centres at integer (u, v): a pixel's point is
depth * ((u - cx) / fx, (v - cy) / fy, 1) in the camera frame (OpenCV axes).
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import trimesh

from perception.frame import CameraIntrinsics, Frame
from robots.cell_config import CameraConfig, CellConfig, load_cell_config
from sim_cell.errors import SceneError
from sim_cell.kinect_noise import KinectNoiseModel
from sim_cell.objects.sim_object import SimObject


def table_mesh(config: CellConfig, floor: bool = True) -> list[trimesh.Trimesh]:
    """The table top slab (top face at z = 0) and, with `floor`, a floor slab, in the world frame."""
    table = config.table
    top = trimesh.creation.box(
        extents=(table.size[0], table.size[1], table.thickness),
        transform=trimesh.transformations.translation_matrix((0.0, 0.0, -table.thickness / 2)),
    )
    meshes = [top]
    if floor:
        meshes.append(
            trimesh.creation.box(
                extents=(8.0, 8.0, 0.05),
                transform=trimesh.transformations.translation_matrix((0.0, 0.0, -table.height - 0.025)),
            )
        )
    return meshes


def build_scene(meshes: list[trimesh.Trimesh]) -> o3d.t.geometry.RaycastingScene:
    """An Open3D ray casting scene of triangle meshes given in the world frame [m]."""
    scene = o3d.t.geometry.RaycastingScene()
    for i, mesh in enumerate(meshes):
        vertices = np.asarray(mesh.vertices, dtype=np.float32)
        faces = np.asarray(mesh.faces, dtype=np.uint32)
        if len(faces) == 0 or not np.all(np.isfinite(vertices)):
            raise SceneError(f"scene mesh {i} is empty or has non-finite vertices")
        scene.add_triangles(o3d.core.Tensor(vertices), o3d.core.Tensor(faces))
    return scene


def camera_intrinsics(camera: CameraConfig) -> CameraIntrinsics:
    """`perception`'s intrinsics of a configured camera."""
    return CameraIntrinsics(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)


class SimulatedKinect:
    """One Azure Kinect (NFOV unbinned depth) at its configured pose.

    With `noise` False it returns the ideal depth (0 only where no surface or out of range).
    """

    def __init__(self, camera: CameraConfig, noise: bool = True, noise_model: KinectNoiseModel | None = None) -> None:
        self.camera = camera
        self.noise = noise
        self.noise_model = noise_model or KinectNoiseModel()
        self.intrinsics = camera_intrinsics(camera)
        u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64), np.arange(camera.height, dtype=np.float64))
        directions_camera = np.stack(
            [(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1
        )
        self._ray_norm = np.linalg.norm(directions_camera, axis=-1).astype(np.float32)  # (H, W)
        R, t = camera.T_world_camera[:3, :3], camera.T_world_camera[:3, 3]
        directions_world = directions_camera.reshape(-1, 3) @ R.T  # (H*W, 3), unit depth along the optical axis
        rays = np.hstack([np.broadcast_to(t, directions_world.shape), directions_world]).astype(np.float32)
        self._rays = o3d.core.Tensor(rays)
        self._directions_world = directions_world.astype(np.float32)

    def capture(self, scene_meshes: list[trimesh.Trimesh], rng: np.random.Generator, timestamp: float = 0.0) -> Frame:
        """A depth frame of `scene_meshes` (world frame) [m]."""
        return self.capture_scene(build_scene(scene_meshes), rng, timestamp)

    def capture_scene(
        self, scene: o3d.t.geometry.RaycastingScene, rng: np.random.Generator, timestamp: float = 0.0
    ) -> Frame:
        """A depth frame of a prepared Open3D scene (reuse one scene for several cameras)."""
        h, w = self.camera.height, self.camera.width
        result = scene.cast_rays(self._rays, nthreads=0)
        t_hit = result["t_hit"].numpy().reshape(h, w)  # = depth, rays have unit z in the camera
        hit = np.isfinite(t_hit)
        depth = np.where(hit, t_hit, np.float32(0.0))
        near, far = self.camera.depth_range
        if self.noise:
            normals = result["primitive_normals"].numpy().reshape(-1, 3)
            cos_incidence = (
                np.abs(np.einsum("ij,ij->i", normals, self._directions_world)).reshape(h, w) / self._ray_norm
            )
            depth = self.noise_model.apply(
                depth, self._ray_norm, cos_incidence, hit, (near, far), rng, self.camera.name
            )
        else:
            depth = np.where(hit & (depth >= near) & (depth <= far), depth, 0.0)
        return Frame(
            depth.astype(np.float32), self.intrinsics, self.camera.T_world_camera.copy(), self.camera.name, timestamp
        )


def render_object_views(
    obj: SimObject,
    T_world_object: np.ndarray,
    cell_config: CellConfig | None,
    rng: np.random.Generator,
    noise: bool = True,
    floor: bool = True,
    noise_model: KinectNoiseModel | None = None,
) -> list[Frame]:
    """Depth frames of `obj` at `T_world_object` on the table, from each of the cell's cameras (config order).

    cell_config: the cell (table and cameras); None for the shipped default. With `floor`
    the floor (z = -table height) is in the scene too. The arms are not rendered.
    noise_model: the error model with `noise` (None: `KinectNoiseModel()`, whose device
    errors are off; `sim_cell.kinect_noise.KINECT_ERRORS` has settings with them on).
    """
    if cell_config is None:
        cell_config = load_cell_config()
    scene = build_scene([obj.mesh_in_world(T_world_object), *table_mesh(cell_config, floor)])
    return [kinect_for(camera, noise, noise_model).capture_scene(scene, rng) for camera in cell_config.cameras]


_KINECTS: dict[tuple, SimulatedKinect] = {}


def kinect_for(
    camera: CameraConfig, noise: bool = True, noise_model: KinectNoiseModel | None = None
) -> SimulatedKinect:
    """A cached `SimulatedKinect` for `camera` (its rays are built once per camera model and pose)."""
    key = (
        camera.name,
        camera.width,
        camera.height,
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        camera.T_world_camera.tobytes(),
        camera.depth_range,
        noise,
        noise_model,
    )
    if key not in _KINECTS:
        if len(_KINECTS) >= 8:
            _KINECTS.pop(next(iter(_KINECTS)))
        _KINECTS[key] = SimulatedKinect(camera, noise, noise_model)
    return _KINECTS[key]


def frame_points(frame: Frame) -> np.ndarray:
    """(N, 3) world-frame points of a frame's valid pixels [m] (pinhole back-projection)."""
    v, u = np.nonzero(frame.depth > 0)
    z = frame.depth[v, u].astype(np.float64)
    K = frame.intrinsics
    points_camera = np.stack([(u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z], axis=-1)
    return points_camera @ frame.T_world_camera[:3, :3].T + frame.T_world_camera[:3, 3]
