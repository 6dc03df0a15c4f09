"""The Azure Kinect camera against a stand-in pyk4a module (the real one needs the SDK).

The stand-in follows pyk4a 1.5's API: PyK4A(config, device_id), start/stop,
get_capture(timeout) -> capture with .depth (uint16 mm), .depth_timestamp_usec and
.transformed_color, calibration.get_camera_matrix / get_distortion_coefficients
(CalibrationType.DEPTH), Config(...) keywords, the enums and K4A exceptions.
"""

from __future__ import annotations

import sys
import types
from enum import IntEnum

import numpy as np
import pytest

from perception import CameraError
from perception.azure_kinect import AzureKinect, AzureKinectConfig, AzureKinectPair

K_DEPTH = np.array([[504.2, 0.0, 321.5], [0.0, 504.3, 329.8], [0.0, 0.0, 1.0]])
DISTORTION = np.array([3.13, 2.32, 8.1e-5, -5.1e-5, 0.13, 3.46, 3.35, 0.66])


def _fake_pyk4a(log: list, depth_shape=(576, 640), timeout=False) -> types.ModuleType:
    m = types.ModuleType("pyk4a")

    class K4AException(Exception):
        pass

    class K4ATimeoutException(K4AException):
        pass

    m.K4AException, m.K4ATimeoutException = K4AException, K4ATimeoutException
    m.DepthMode = IntEnum(
        "DepthMode", "OFF NFOV_2X2BINNED NFOV_UNBINNED WFOV_2X2BINNED WFOV_UNBINNED PASSIVE_IR", start=0
    )
    m.WiredSyncMode = IntEnum("WiredSyncMode", "STANDALONE MASTER SUBORDINATE", start=0)
    m.ColorResolution = IntEnum("ColorResolution", "OFF RES_720P RES_1080P", start=0)
    m.FPS = IntEnum("FPS", "FPS_5 FPS_15 FPS_30", start=0)
    m.CalibrationType = IntEnum("CalibrationType", "DEPTH COLOR GYRO ACCEL", start=0)

    class Config:
        def __init__(
            self,
            color_resolution=m.ColorResolution.RES_720P,
            depth_mode=m.DepthMode.NFOV_UNBINNED,
            camera_fps=m.FPS.FPS_30,
            synchronized_images_only=True,
            wired_sync_mode=m.WiredSyncMode.STANDALONE,
            subordinate_delay_off_master_usec=0,
            **kwargs,
        ):
            self.color_resolution, self.depth_mode, self.camera_fps = color_resolution, depth_mode, camera_fps
            self.synchronized_images_only, self.wired_sync_mode = synchronized_images_only, wired_sync_mode
            self.subordinate_delay_off_master_usec = subordinate_delay_off_master_usec

    class Calibration:
        def get_camera_matrix(self, camera):
            if camera != m.CalibrationType.DEPTH:
                raise ValueError("test asks for the depth camera only")
            return K_DEPTH.copy()

        def get_distortion_coefficients(self, camera):
            return DISTORTION.copy()

    class Capture:
        def __init__(self, device_id):
            depth = np.zeros(depth_shape, dtype=np.uint16)
            depth[100:200, 300:400] = 1234 + device_id
            self.depth, self.depth_timestamp_usec = depth, 2_500_000
            self.transformed_color = np.zeros((*depth_shape, 4), dtype=np.uint8)
            self.transformed_color[..., 0] = 255  # blue in BGRA
            self.ir = np.full(depth_shape, 300 + device_id, dtype=np.uint16)

    class PyK4A:
        def __init__(self, config=None, device_id=0, thread_safe=True):
            self._config, self._device_id, self.is_running = config, device_id, False
            log.append(("init", device_id, config))

        def start(self):
            self.is_running = True
            log.append(("start", self._device_id))

        def stop(self):
            self.is_running = False
            log.append(("stop", self._device_id))

        @property
        def calibration(self):
            return Calibration()

        def get_capture(self, timeout=-1):
            if timeout and timeout_flag[0]:
                raise K4ATimeoutException()
            return Capture(self._device_id)

    timeout_flag = [timeout]
    m.Config, m.PyK4A = Config, PyK4A
    return m


@pytest.fixture
def fake_pyk4a(monkeypatch):
    log: list = []
    module = _fake_pyk4a(log)
    monkeypatch.setitem(sys.modules, "pyk4a", module)
    return module, log


def test_frame_in_metres_with_device_calibration(fake_pyk4a) -> None:
    _, log = fake_pyk4a
    T = np.eye(4)
    T[:3, 3] = (0.05, 1.15, 0.95)
    with AzureKinect(AzureKinectConfig("kinect_left", T_world_camera=T, device_id=0)) as camera:
        frame = camera.capture()
    assert frame.depth.shape == (576, 640) and frame.depth.dtype == np.float32
    assert frame.depth[150, 350] == pytest.approx(1.234) and frame.depth[0, 0] == 0.0
    assert (frame.intrinsics.fx, frame.intrinsics.cy) == (504.2, 329.8)
    assert np.allclose(frame.intrinsics.distortion, DISTORTION)
    assert np.array_equal(frame.T_world_camera, T) and frame.timestamp == pytest.approx(2.5)
    config = log[0][2]
    assert config.depth_mode.name == "NFOV_UNBINNED" and config.wired_sync_mode.name == "STANDALONE"
    assert [entry[0] for entry in log] == ["init", "start", "stop"]


def test_pair_syncs_master_and_subordinate(fake_pyk4a) -> None:
    _, log = fake_pyk4a
    configs = [
        AzureKinectConfig("kinect_left", device_id=0, sync="master"),
        AzureKinectConfig("kinect_right", device_id=1, sync="subordinate", subordinate_delay_usec=200),
    ]
    with AzureKinectPair(configs) as pair:
        frames = pair.capture()
    assert [f.camera_name for f in frames] == ["kinect_left", "kinect_right"]
    assert frames[1].depth[150, 350] == pytest.approx(1.235)
    inits = {entry[1]: entry[2] for entry in log if entry[0] == "init"}
    assert inits[0].wired_sync_mode.name == "MASTER" and inits[1].wired_sync_mode.name == "SUBORDINATE"
    assert inits[1].subordinate_delay_off_master_usec == 200 and inits[0].subordinate_delay_off_master_usec == 0
    starts = [entry[1] for entry in log if entry[0] == "start"]
    stops = [entry[1] for entry in log if entry[0] == "stop"]
    assert starts == [1, 0] and stops == [0, 1]  # subordinate first, master last; reverse on stop


def test_infrared_shares_the_depth_calibration(fake_pyk4a) -> None:
    with AzureKinect(AzureKinectConfig("k", device_id=2)) as camera:
        ir = camera.capture_infrared()
    assert ir.image.shape == (576, 640) and ir.image[0, 0] == 302.0 and ir.camera_name == "k"
    assert ir.intrinsics == camera.intrinsics and ir.timestamp == pytest.approx(2.5)
    assert ir.as_uint8().max() == 255


def test_colour_is_reordered_to_rgb(fake_pyk4a) -> None:
    with AzureKinect(AzureKinectConfig("k", color=True)) as camera:
        frame = camera.capture()
    assert frame.color.shape == (576, 640, 3) and frame.color[0, 0].tolist() == [0, 0, 255]


def test_timeout_and_use_before_connect(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyk4a", _fake_pyk4a([], timeout=True))
    camera = AzureKinect(AzureKinectConfig("k", timeout_ms=50))
    with pytest.raises(CameraError, match="not connected"):
        camera.capture()
    camera.connect()
    with pytest.raises(CameraError, match="no frame within 50 ms"):
        camera.capture()
    camera.disconnect()


def test_wrong_depth_mode_size(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyk4a", _fake_pyk4a([], depth_shape=(512, 512)))
    with AzureKinect(AzureKinectConfig("k")) as camera, pytest.raises(CameraError, match="512 x 512 px"):
        camera.capture()


def test_missing_pyk4a_names_it(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyk4a", None)  # import raises ImportError
    with pytest.raises(CameraError, match="pyk4a"):
        AzureKinect(AzureKinectConfig("k")).connect()


def test_bad_configs() -> None:
    with pytest.raises(CameraError, match="sync is 'leader'"):
        AzureKinectConfig("k", sync="leader")
    with pytest.raises(CameraError, match="interfere"):
        AzureKinectConfig("k", sync="subordinate", subordinate_delay_usec=0)
    with pytest.raises(CameraError, match="master', 'subordinate"):
        AzureKinectPair(
            [AzureKinectConfig("a", sync="subordinate", device_id=1), AzureKinectConfig("b", sync="master")]
        )
