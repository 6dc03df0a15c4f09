"""The ChArUco board rendered by MuJoCo (EGL) in the simulated Kinects' infrared: detected where it is."""

from __future__ import annotations

import numpy as np
import pytest

from perception.calibration.charuco import CharucoBoardSpec, detect_board, detector_offset_px, project_points
from perception.frame import CameraIntrinsics
from robots.cell_config import load_cell_config
from sim_cell.board_scene import BoardScene
from sim_cell.kinect_noise import KINECT_ERRORS

CELL = load_cell_config()
SPEC = CharucoBoardSpec()


def _facing(camera, centre: np.ndarray) -> np.ndarray:
    z = centre - camera.T_world_camera[:3, 3]
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, centre - R @ SPEC.centre
    return T


@pytest.fixture(scope="module")
def scene():
    scene = BoardScene(CELL, SPEC, KINECT_ERRORS["kinect"])
    yield scene
    scene.close()


def test_board_is_detected_where_it_is_in_a_rendered_infrared_image(scene) -> None:
    camera = CELL.cameras[0]
    T_world_board = _facing(camera, np.array([0.0, 0.25, 0.35]))
    images, frames = scene.capture(T_world_board, np.random.default_rng(0))
    image = images[camera.name]
    assert image.image.shape == (camera.height, camera.width)
    detection = detect_board(image.as_uint8(), SPEC, image.intrinsics, camera.name)
    assert detection is not None and len(detection) == len(SPEC.corner_points())  # all 20 inner corners
    T_camera_board = np.linalg.inv(camera.T_world_camera) @ T_world_board
    truth = project_points(
        SPEC.corner_points()[detection.ids] @ T_camera_board[:3, :3].T + T_camera_board[:3, 3], image.intrinsics
    )
    error = detection.pixels - truth
    assert np.all(np.abs(error.mean(axis=0)) < 0.1) and np.sqrt(np.mean(np.sum(error**2, axis=1))) < 0.3  # [px]
    # the depth frame of the same moment sees the board's face where it is
    frame = frames[0]
    centre_camera = T_camera_board[:3, :3] @ SPEC.centre + T_camera_board[:3, 3]
    u, v = np.rint(project_points(centre_camera[None], image.intrinsics)[0]).astype(int)
    assert frame.depth[v, u] == pytest.approx(centre_camera[2], abs=0.02)


def test_the_other_camera_sees_the_back_of_the_board(scene) -> None:
    images, _ = scene.capture(_facing(CELL.cameras[0], np.array([0.0, 0.25, 0.35])), np.random.default_rng(1))
    other = images[CELL.cameras[1].name]
    assert detect_board(other.as_uint8(), SPEC, other.intrinsics) is None


def test_detected_corners_are_in_the_centre_convention_whatever_the_opencv_release() -> None:
    """The board's own printed image, at another scale than the offset is measured at: every
    corner is found on the boundary between its pixels, at most 0.05 px off."""
    image = np.pad(SPEC.image(pixels_per_metre=1400.0), 30, constant_values=255)
    intrinsics = CameraIntrinsics(image.shape[1], image.shape[0], 1400.0, 1400.0, 0.0, 0.0)
    detection = detect_board(image, SPEC, intrinsics)
    assert detection is not None and len(detection) == len(SPEC.corner_points())
    expected = SPEC.corner_points()[detection.ids, :2] * 1400.0 + 30 - 0.5  # boundary between pixels
    np.testing.assert_allclose(detection.pixels, expected, atol=0.05)
    assert detector_offset_px(SPEC) in (0.0, 0.5)  # the two conventions OpenCV releases have used
