"""The simulated cell as a calibration rig: arms that move the board, Kinects that see it.

The true cell differs from the cell file the procedure plans with: its cameras and the
right arm's base stand where `perturbed_cell` put them, the board sits on each flange a
little off its nominal mount, the joint encoders read with a small noise. The procedure
sees only the joint readings and the images (MuJoCo infrared, ray-cast depth with the
Kinect's error model), as on the real cell.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from perception.calibration.charuco import CharucoBoardSpec
from perception.frame import CameraIntrinsics, Frame
from perception.infrared_image import InfraredImage
from robots.arm_kinematics import ur5e_kinematics
from robots.cell_config import CellConfig
from sim_cell.board_scene import BoardScene
from sim_cell.kinect import camera_intrinsics
from sim_cell.kinect_noise import KinectNoiseModel


def random_rigid(translation: float, angle: float, rng: np.random.Generator) -> np.ndarray:
    """(4, 4): rotation of `angle` [rad] about a random axis, shift of `translation` [m] in a random direction."""
    axis, direction = rng.normal(size=3), rng.normal(size=3)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
    T[:3, 3] = translation * direction / np.linalg.norm(direction)
    return T


def perturbed_cell(
    nominal: CellConfig, rng: np.random.Generator, camera_error: tuple[float, float], base_error: tuple[float, float]
) -> CellConfig:
    """The true cell: each camera moved by `camera_error` (translation [m], angle [rad]) about
    its own centre, the right base by `base_error` (the left base defines the cell frame)."""
    cameras = []
    for camera in nominal.cameras:
        E = random_rigid(*camera_error, rng)
        T = camera.T_world_camera.copy()
        T[:3, :3] = E[:3, :3] @ T[:3, :3]
        T[:3, 3] = T[:3, 3] + E[:3, 3]
        cameras.append(replace(camera, T_world_camera=T))
    arms = tuple(
        replace(a, T_world_base=_standing(a.T_world_base @ random_rigid(*base_error, rng))) if a.name == "right" else a
        for a in nominal.arms
    )
    return replace(nominal, cameras=tuple(cameras), arms=arms)


def _standing(T_world_base: np.ndarray) -> np.ndarray:
    """A base moved by an error still stands on the table top, not in it (z >= 0)."""
    T = T_world_base.copy()
    T[2, 3] = abs(T[2, 3])
    return T


class SimulatedRig:
    """The `cell.calibration.CalibrationRig` of the simulated cell `truth`.

    mounts: arm -> true T_flange_board; joint_noise: std of the encoder readings [rad].
    """

    def __init__(
        self,
        truth: CellConfig,
        mounts: dict[str, np.ndarray],
        rng: np.random.Generator,
        spec: CharucoBoardSpec = CharucoBoardSpec(),
        noise_model: KinectNoiseModel | None = None,
        joint_noise: float = 2e-5,
    ) -> None:
        self.truth, self.mounts, self.rng, self.joint_noise = truth, mounts, rng, joint_noise
        self.scene = BoardScene(truth, spec, noise_model)
        self.intrinsics: dict[str, CameraIntrinsics] = {c.name: camera_intrinsics(c) for c in truth.cameras}
        self._arm, self._q = "left", truth.arm("left").home.copy()

    def move_arm(self, arm: str, q: np.ndarray) -> np.ndarray:
        self._arm, self._q = arm, np.asarray(q, dtype=np.float64).copy()
        return self._q + self.rng.normal(0.0, self.joint_noise, 6)

    def capture(self) -> tuple[dict[str, InfraredImage], list[Frame]]:
        T_world_board = (
            self.truth.arm(self._arm).T_world_base @ ur5e_kinematics().tool_pose(self._q) @ self.mounts[self._arm]
        )
        return self.scene.capture(T_world_board, self.rng)

    def close(self) -> None:
        self.scene.close()

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
