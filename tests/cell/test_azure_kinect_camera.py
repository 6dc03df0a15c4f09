"""The Azure Kinect camera backend over perception's pyk4a class, with the stand-in pyk4a."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from cell.backends.azure_kinect_camera import AzureKinectCamera
from cell.errors import CameraError, DeviceConnectionError
from cell.hardware.factory import camera_config_from_table, make_camera
from perception.errors import CameraError as PerceptionCameraError
from robots.cell_config import load_cell_config
from tests.perception.test_azure_kinect import _fake_pyk4a


def _camera(name: str, **raw):
    calibration = load_cell_config().camera(name)
    config = camera_config_from_table(
        f"[hardware.cameras.{name}]", {"name": name, "kind": "azure_kinect", **raw}, calibration=calibration
    )
    return make_camera(config), calibration


def test_frames_carry_the_cell_extrinsic_and_the_device_intrinsics(monkeypatch):
    log: list = []
    monkeypatch.setitem(sys.modules, "pyk4a", _fake_pyk4a(log))
    camera, calibration = _camera("kinect_right", device_id=1, sync="subordinate", subordinate_delay_usec=200)
    assert isinstance(camera, AzureKinectCamera) and camera.connect_order == -1
    with camera:
        frame = camera.capture()
    assert frame.camera_name == "kinect_right"
    np.testing.assert_allclose(frame.T_world_camera, calibration.T_world_camera)
    assert frame.depth[150, 350] == pytest.approx(1.235) and frame.intrinsics.fx == pytest.approx(504.2)
    config = log[0][2]
    assert config.wired_sync_mode.name == "SUBORDINATE" and config.subordinate_delay_off_master_usec == 200
    assert [entry[0] for entry in log] == ["init", "start", "stop"]


def test_missing_sdk_and_bad_config(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyk4a", None)  # import fails, as on a machine without the SDK
    camera, _ = _camera("kinect_left")

    with pytest.raises(DeviceConnectionError, match="pyk4a"):
        camera.connect()
    with pytest.raises(CameraError, match="sync"):  # perception's one Kinect config validates
        _camera("kinect_left", sync="slave")
    assert CameraError is PerceptionCameraError  # one camera error for the device layer and perception
