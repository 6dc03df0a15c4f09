"""The real cell as a calibration rig: the cell file's UR arms and Kinects (`cell calibrate --execute`).

Each move is a straight joint-space line checked for collisions on the nominal cell
model (as homing is), at a fifth of the joint limits; the board is mounted on the flange
by the operator before the run. The Kinects give their active-infrared image through the
k4a interface (factory intrinsics of the depth camera) and their depth image.
"""

from __future__ import annotations

from typing import Protocol, cast

import numpy as np

from cell.errors import CameraError, HardwareConfigError, RoutineError
from cell.hardware.bimanual_cell import SIDES, BimanualCell
from perception.frame import CameraIntrinsics, Frame
from perception.infrared_image import InfraredImage
from planning.timing import time_linear_path
from robots.cell_config import CellConfig
from robots.cell_model import build_cell_model
from robots.joint_limits import JointLimits

SPEED_SCALE = 0.2


class InfraredCamera(Protocol):
    """A camera that also gives its active-infrared image (the Kinect backends)."""

    name: str

    @property
    def intrinsics(self) -> CameraIntrinsics: ...

    def capture_infrared(self) -> InfraredImage: ...

    def capture(self) -> Frame: ...


class HardwareRig:
    """`cell.calibration.CalibrationRig` on the devices of `config`'s [hardware] table."""

    def __init__(self, config: CellConfig) -> None:
        if not config.hardware:
            raise HardwareConfigError(
                f"{config.source} has no [hardware] table: `cell calibrate` on the real cell needs its devices"
            )
        self.config = config
        self.cell = build_cell_model(config)
        self.hardware = BimanualCell.from_hardware_table(config.hardware, config)
        self.intrinsics: dict[str, CameraIntrinsics] = {}

    def __enter__(self) -> HardwareRig:
        self.hardware.connect()
        for camera in self.hardware.cameras:
            if not hasattr(camera, "capture_infrared"):
                self.hardware.disconnect()
                raise CameraError(
                    f"camera {camera.name!r} ({camera.config.kind}) gives no infrared image; calibrate with the Kinects"
                )
            self.intrinsics[camera.name] = cast(InfraredCamera, camera).intrinsics
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.hardware.stop()
        finally:
            self.hardware.disconnect()

    def move_arm(self, arm: str, q: np.ndarray) -> np.ndarray:
        q_now = self.hardware.joint_positions()
        q_goal = q_now.copy()
        k = SIDES.index(arm)
        q_goal[6 * k : 6 * k + 6] = q
        for a in np.linspace(0.0, 1.0, 25):
            hits = self.cell.collisions((1 - a) * q_now + a * q_goal)
            if hits:
                raise RoutineError(
                    f"the move to the next board pose would collide ({hits[0][0]} / {hits[0][1]}); nothing moved"
                )
        timed = time_linear_path(np.stack([q_now, q_goal]), JointLimits.ur5e_pair(SPEED_SCALE))
        result = self.hardware.execute(timed.t, timed.q)  # both arms streamed; a fault of one stops both
        if not result.completed:
            raise RoutineError(f"the {arm} arm did not reach the board pose: {result.describe()}")
        return self.hardware.joint_positions()[6 * k : 6 * k + 6]

    def capture(self) -> tuple[dict[str, InfraredImage], list[Frame]]:
        cameras = [cast(InfraredCamera, camera) for camera in self.hardware.cameras]  # checked on __enter__
        images = {camera.name: camera.capture_infrared() for camera in cameras}
        return images, [camera.capture() for camera in self.hardware.cameras]
