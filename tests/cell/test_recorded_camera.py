"""Replaying a capture folder written in the perception capture format."""

from __future__ import annotations

import numpy as np
import pytest

from cell.backends.recorded_camera import RecordedCamera, RecordedCameraConfig
from cell.errors import CameraError, HardwareConfigError
from cell.hardware import make_camera
from cell.hardware.factory import camera_config_from_table
from perception.capture import write_capture
from perception.frame import CameraIntrinsics, Frame
from robots.cell_config import load_cell_config


def _frame(name: str, depth_value: float, T: np.ndarray) -> Frame:
    intrinsics = CameraIntrinsics(width=64, height=48, fx=50.0, fy=50.0, cx=32.0, cy=24.0)
    depth = np.full((48, 64), depth_value, dtype=np.float32)
    depth[:10, :10] = 0.0
    return Frame(depth=depth, intrinsics=intrinsics, T_world_camera=T, camera_name=name, timestamp=1.5)


def test_replays_each_camera_of_a_capture(tmp_path):
    T_left, T_right = np.eye(4), np.eye(4)
    T_right[:3, 3] = (0.1, -1.0, 0.9)
    write_capture(tmp_path, [_frame("kinect_left", 1.25, T_left), _frame("kinect_right", 0.8, T_right)])
    right = make_camera(RecordedCameraConfig(name="kinect_right", folder=str(tmp_path)))
    assert isinstance(right, RecordedCamera)
    with right:
        frame = right.capture()
        again = right.capture()
    assert frame.camera_name == "kinect_right" and right.captures == 2
    assert frame.depth[20, 20] == pytest.approx(0.8, abs=1e-3) and frame.depth[0, 0] == 0.0
    np.testing.assert_allclose(frame.T_world_camera, T_right)
    np.testing.assert_array_equal(frame.depth, again.depth)


def test_cell_extrinsics_override_and_table_parsing(tmp_path):
    write_capture(tmp_path, [_frame("cam_a", 1.0, np.eye(4))])
    calibration = load_cell_config().camera("kinect_left")
    config = camera_config_from_table(
        "[hardware.cameras.kinect_left]",
        {
            "name": "kinect_left",
            "kind": "recorded",
            "folder": str(tmp_path),
            "camera_name": "cam_a",
            "use_cell_extrinsics": True,
        },
        calibration=calibration,
    )
    with make_camera(config) as camera:
        frame = camera.capture()
    assert frame.camera_name == "kinect_left"
    np.testing.assert_allclose(frame.T_world_camera, calibration.T_world_camera)
    with pytest.raises(HardwareConfigError, match="unknown key"):
        camera_config_from_table("[hardware.cameras.x]", {"kind": "recorded", "folder": "f", "fps": 30})
    with pytest.raises(HardwareConfigError, match="Available kinds"):
        camera_config_from_table("[hardware.cameras.x]", {"kind": "webcam"})


def test_missing_camera_and_empty_depth(tmp_path):
    sparse = _frame("kinect_left", 0.0, np.eye(4))
    sparse.depth[30, 30] = 1.0  # one valid pixel of 3072: below the 1 % a usable frame needs
    write_capture(tmp_path, [sparse])
    with pytest.raises(CameraError, match="Cameras in it"):
        make_camera(RecordedCameraConfig(name="kinect_right", folder=str(tmp_path))).connect()
    with make_camera(RecordedCameraConfig(name="kinect_left", folder=str(tmp_path))) as camera:
        with pytest.raises(CameraError, match="valid depth"):
            camera.capture()
