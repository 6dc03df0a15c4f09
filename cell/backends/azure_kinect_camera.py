"""An Azure Kinect as a `Camera`: perception's pyk4a camera class behind the device interface.

The depth intrinsics and distortion come from the device's factory calibration
(`perception.azure_kinect.AzureKinect` reads them on connect, through the k4a API that
Orbbec Femto cameras with the K4A wrapper speak too); the extrinsic is the cell file's
calibration of this camera. Two Kinects in wired sync: give one `sync = "master"` and
the other `sync = "subordinate"`; the subordinate is connected first (`connect_order`),
since the master's sync pulse starts both.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

from cell.errors import DeviceConnectionError, HardwareConfigError
from cell.hardware.camera import Camera, CameraDeviceConfig
from perception.azure_kinect import AzureKinect, AzureKinectConfig
from perception.errors import CameraError, PerceptionError
from perception.frame import CameraIntrinsics, Frame
from perception.infrared_image import InfraredImage


@dataclass(frozen=True)
class AzureKinectCameraConfig(CameraDeviceConfig, AzureKinectConfig):
    """perception's `AzureKinectConfig` (device_id, sync, subordinate_delay_usec,
    timeout_ms, color: one definition, validated there) plus the fields every camera
    backend has. Its `T_world_camera` is taken from the cell file's calibration."""

    kind: str = "azure_kinect"


class AzureKinectCamera(Camera):
    """One Azure Kinect (NFOV unbinned depth) placed by the cell file's extrinsic."""

    config: AzureKinectCameraConfig
    MAX_FRAME_TIMEOUT_MS = 60_000  # a frame later than a minute is a camera that stopped answering

    def __init__(self, config: AzureKinectCameraConfig) -> None:
        super().__init__(config)
        timeout = config.timeout_ms
        if isinstance(timeout, bool) or not isinstance(timeout, int) or not 0 < timeout <= self.MAX_FRAME_TIMEOUT_MS:
            raise HardwareConfigError(
                f"azure_kinect camera {config.name!r}: timeout_ms must be a deadline in 1..{self.MAX_FRAME_TIMEOUT_MS} ms "
                f"for each frame, got {timeout!r} (the SDK's -1 would wait for ever)"
            )
        if config.calibration is None:
            raise HardwareConfigError(
                f"azure_kinect camera {config.name!r} needs the cell file's calibration (T_world_camera); "
                "build it through BimanualCell.from_hardware_table"
            )
        self.calibration = config.calibration
        self._kinect: Any = None

    @property
    def connect_order(self) -> int:
        return -1 if self.config.sync == "subordinate" else 0

    def _connect(self) -> None:
        c = self.config
        try:
            kinect = AzureKinect(dataclasses.replace(c, T_world_camera=self.calibration.T_world_camera))
            kinect.connect()
        except PerceptionError as error:
            raise DeviceConnectionError(f"Azure Kinect {c.name!r} (device {c.device_id}): {error}") from None
        self._kinect = kinect

    def _disconnect(self) -> None:
        kinect, self._kinect = self._kinect, None
        if kinect is not None and kinect.is_connected:
            kinect.disconnect()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """The device's factory intrinsics and distortion of the depth camera (read on connect)."""
        self.require_connected()
        return self._kinect.intrinsics

    def _capture(self) -> Frame:
        return _as_camera_error(self._kinect.capture)

    def capture_infrared(self) -> InfraredImage:
        """The active-infrared image, in the depth camera's geometry (for `cell calibrate`)."""
        self.require_connected()
        return _as_camera_error(self._kinect.capture_infrared)


T = TypeVar("T")


def _as_camera_error(read: Callable[[], T]) -> T:
    """`read()`, with any perception fault of the read reported as the camera's."""
    try:
        return read()
    except CameraError:
        raise
    except PerceptionError as error:
        raise CameraError(str(error)) from None
