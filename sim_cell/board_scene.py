"""The calibration board in simulation: MuJoCo renders each Kinect's infrared image (EGL).

The scene holds the table, the floor and a textured ChArUco board on a mocap body; each
camera of the (true) cell is a MuJoCo camera with the Kinect's depth intrinsics (focal
length and principal point in pixels, OpenCV's pixel-centre convention), so a corner
projects where `perception` expects it. The Kinect's infrared is active: its emitter sits
at the camera, so the image is the scene lit by a headlight (cos of incidence) falling
off with the square of the distance, slightly blurred, with read and shot noise. The
depth image of the same moment comes from `sim_cell.kinect` (ray casting, the Kinect's
error model) with the board in the scene. The arms are not drawn.

Rendering runs headless on EGL (a GPU, or Mesa's llvmpipe on the CPU); the context is
made here, whatever `MUJOCO_GL` says.
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
import trimesh
from PIL import Image
from scipy.ndimage import gaussian_filter
from scipy.spatial.transform import Rotation

from perception.calibration.charuco import CharucoBoardSpec
from perception.frame import Frame
from perception.infrared_image import InfraredImage
from robots.cell_config import CellConfig
from sim_cell.errors import SimCellError
from sim_cell.kinect import SimulatedKinect, build_scene, camera_intrinsics, table_mesh
from sim_cell.kinect_noise import KinectNoiseModel

BOARD_THICKNESS = 0.005  # [m] the board's backing plate
_GL_FROM_CV = np.diag([1.0, -1.0, -1.0])  # OpenCV camera axes (z forward, y down) -> MuJoCo's (-z forward, y up)


@dataclass(frozen=True)
class InfraredModel:
    """The simulated infrared image: brightness of white at `reference_distance` [m] facing
    the camera (1.0), `blur` [px] of the optics, `read_noise` and `shot_noise` (std as
    a fraction of white, the latter times sqrt(brightness)), `ambient` brightness."""

    reference_distance: float = 1.0
    blur: float = 0.6
    read_noise: float = 0.01
    shot_noise: float = 0.02
    ambient: float = 0.02


def _mjcf(cell: CellConfig, spec: CharucoBoardSpec) -> str:
    w, h = spec.size
    t = BOARD_THICKNESS
    table = cell.table
    cameras = []
    for camera in cell.cameras:
        R = camera.T_world_camera[:3, :3] @ _GL_FROM_CV
        qx, qy, qz, qw = Rotation.from_matrix(R).as_quat()
        p = camera.T_world_camera[:3, 3]
        # principal point offset from the image centre, OpenCV centre-of-pixel convention
        ppx, ppy = (camera.width / 2 - 0.5) - camera.cx, (camera.height / 2 - 0.5) - camera.cy
        cameras.append(
            f'<camera name="{camera.name}" pos="{p[0]} {p[1]} {p[2]}" quat="{qw} {qx} {qy} {qz}" '
            f'focalpixel="{camera.fx} {camera.fy}" principalpixel="{ppx} {ppy}" '
            f'resolution="{camera.width} {camera.height}" sensorsize="1 1"/>'
        )
    width = max(c.width for c in cell.cameras)
    height = max(c.height for c in cell.cameras)
    # the printed face: two triangles facing -z of the board frame, texture row 0 at y = 0
    vertices = f"0 0 0  {w} 0 0  {w} {h} 0  0 {h} 0"
    return f"""
<mujoco model="calibration board">
  <visual>
    <global offwidth="{width}" offheight="{height}"/>
    <quality offsamples="8"/>
    <headlight ambient="0 0 0" diffuse="1 1 1" specular="0 0 0"/>
    <map znear="0.05" zfar="20"/>
  </visual>
  <asset>
    <texture name="board" type="2d" file="board.png"/>
    <material name="board" texture="board" specular="0" shininess="0" reflectance="0"/>
    <mesh name="face" vertex="{vertices}" face="0 2 1  0 3 2" texcoord="0 0  1 0  1 1  0 1" inertia="shell"/>
  </asset>
  <worldbody>
    <geom type="box" size="{table.size[0] / 2} {table.size[1] / 2} {table.thickness / 2}" pos="0 0 {-table.thickness / 2}" rgba="0.45 0.45 0.45 1"/>
    <geom type="box" size="4 4 0.025" pos="0 0 {-table.height - 0.025}" rgba="0.25 0.25 0.25 1"/>
    <body name="board" mocap="true">
      <geom type="mesh" mesh="face" material="board" contype="0" conaffinity="0"/>
      <geom type="box" size="{w / 2} {h / 2} {t / 2}" pos="{w / 2} {h / 2} {t / 2 + 1e-4}" rgba="0.6 0.6 0.6 1" contype="0" conaffinity="0"/>
    </body>
    {"".join(cameras)}
  </worldbody>
</mujoco>"""


def board_mesh(spec: CharucoBoardSpec, T_world_board: np.ndarray) -> trimesh.Trimesh:
    """The board's plate (face at board z = 0, plate behind it) in the world frame [m], for ray casting."""
    w, h = spec.size
    plate = trimesh.creation.box(
        [w, h, BOARD_THICKNESS],
        transform=trimesh.transformations.translation_matrix([w / 2, h / 2, BOARD_THICKNESS / 2]),
    )
    return plate.apply_transform(T_world_board)


class BoardScene:
    """Render what the cell's cameras see of a board at a given pose: infrared and depth.

    cell: the true cell (its camera poses are where the simulated cameras really are);
    noise_model: the Kinects' depth error model (with `camera_*` bias options for a
    device-specific bias that `cell calibrate` measures).
    """

    def __init__(
        self,
        cell: CellConfig,
        spec: CharucoBoardSpec = CharucoBoardSpec(),
        noise_model: KinectNoiseModel | None = None,
        infrared: InfraredModel = InfraredModel(),
    ) -> None:
        import mujoco  # MuJoCo loads on first use: importing this module stays cheap, MUJOCO_GL can be set first

        self.cell, self.spec, self.infrared = cell, spec, infrared
        buffer = io.BytesIO()
        Image.fromarray(spec.image()).save(buffer, format="PNG")
        self.model = mujoco.MjModel.from_xml_string(_mjcf(cell, spec), assets={"board.png": buffer.getvalue()})
        self.data = mujoco.MjData(self.model)
        self._context = _EglContext(self.model)
        self._kinects = {c.name: SimulatedKinect(c, noise=True, noise_model=noise_model) for c in cell.cameras}
        self._ideal = {c.name: SimulatedKinect(c, noise=False) for c in cell.cameras}
        self._static = table_mesh(cell, floor=True)

    def close(self) -> None:
        self._context.free()

    def _set_board(self, T_world_board: np.ndarray) -> None:
        import mujoco

        qx, qy, qz, qw = Rotation.from_matrix(T_world_board[:3, :3]).as_quat()
        self.data.mocap_pos[0] = T_world_board[:3, 3]
        self.data.mocap_quat[0] = (qw, qx, qy, qz)
        mujoco.mj_forward(self.model, self.data)

    def capture(
        self, T_world_board: np.ndarray, rng: np.random.Generator
    ) -> tuple[dict[str, InfraredImage], list[Frame]]:
        """Each camera's infrared image (name -> image) and depth frames (config order) with the board at T_world_board."""
        self._set_board(T_world_board)
        scene = build_scene([*self._static, board_mesh(self.spec, T_world_board)])
        images, frames = {}, []
        for i, camera in enumerate(self.cell.cameras):
            grey = self._context.render(self.model, self.data, i, camera.width, camera.height)
            ideal = self._ideal[camera.name].capture_scene(scene, rng).depth
            images[camera.name] = InfraredImage(
                self._infrared(grey, ideal, camera, rng), camera_intrinsics(camera), camera.name
            )
            frames.append(self._kinects[camera.name].capture_scene(scene, rng))
        return images, frames

    def _infrared(self, grey: np.ndarray, depth: np.ndarray, camera, rng: np.random.Generator) -> np.ndarray:
        m = self.infrared
        u, v = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
        ray2 = 1.0 + ((u - camera.cx) / camera.fx) ** 2 + ((v - camera.cy) / camera.fy) ** 2
        distance2 = np.where(depth > 0, depth.astype(np.float64) ** 2 * ray2, np.inf)
        brightness = grey * np.minimum(m.reference_distance**2 / distance2, 4.0) + m.ambient
        brightness = gaussian_filter(brightness, m.blur) if m.blur > 0 else brightness
        std = m.read_noise + m.shot_noise * np.sqrt(np.maximum(brightness, 0.0))
        return np.maximum(brightness + std * rng.standard_normal(brightness.shape), 0.0).astype(np.float32)


class _EglContext:
    """An offscreen EGL OpenGL context and MuJoCo render context for one model."""

    def __init__(self, model) -> None:
        import mujoco

        try:
            from mujoco.egl import GLContext
        except (ImportError, RuntimeError) as error:
            raise SimCellError(
                f"MuJoCo's EGL rendering is not available ({error}); it needs libEGL (Mesa or a GPU driver)"
            ) from None
        width, height = model.vis.global_.offwidth, model.vis.global_.offheight
        try:
            self.gl = GLContext(width, height)
            self.gl.make_current()
        except Exception as error:  # EGL reports failures as several exception types
            raise SimCellError(f"could not open an EGL context for MuJoCo rendering: {error}") from None
        self.scene = mujoco.MjvScene(model, maxgeom=64)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)

    def render(self, model, data, camera_id: int, width: int, height: int) -> np.ndarray:
        """(H, W) float brightness in [0, 1] seen by MuJoCo camera `camera_id`."""
        import mujoco

        self.gl.make_current()
        self.camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        viewport = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(viewport, self.scene, self.context)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, viewport, self.context)
        return np.flipud(rgb[..., 0]).astype(np.float64) / 255.0

    def free(self) -> None:
        self.context.free()
        self.gl.free()
