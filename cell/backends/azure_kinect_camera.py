"""An Azure Kinect as a `Camera`: perception's pyk4a camera class behind the device interface.

The depth intrinsics and distortion come from the device's factory calibration
(`perception.azure_kinect.AzureKinect` reads them on connect); the extrinsic is the cell
file's calibration of this camera. Two Kinects in wired sync: give one `sync =
"master"` and the other `sync = "subordinate"`; the subordinate is connected first
(`connect_order`), since the master's sync pulse starts both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cell.errors import CameraError, DeviceConnectionError, HardwareConfigError
from cell.hardware.camera import Camera, CameraDeviceConfig
from perception.frame import Frame


@dataclass(frozen=True)
class AzureKinectCameraConfig(CameraDeviceConfig):
    """device_id: index among the connected Kinects; sync: "standalone", "master" or
    "subordinate"; subordinate_delay_usec [us] (>= 160); timeout_ms: longest wait for a
    frame; color: also return the colour image registered to depth."""

    kind: str = "azure_kinect"
    device_id: int = 0
    sync: str = "standalone"
    subordinate_delay_usec: int = 160
    timeout_ms: int = 1000
    color: bool = False

    def __post_init__(self) -> None:
        if self.sync not in ("standalone", "master", "subordinate"):
            raise HardwareConfigError(
                f"azure_kinect camera {self.name!r}: sync {self.sync!r}. Allowed: ['standalone', 'master', 'subordinate']"
            )
        if not isinstance(self.device_id, int) or self.device_id < 0:
            raise HardwareConfigError(f"azure_kinect camera {self.name!r}: device_id must be an index >= 0, got {self.device_id!r}")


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
        self._kinect: Any = None

    @property
    def connect_order(self) -> int:
        return -1 if self.config.sync == "subordinate" else 0

    def _connect(self) -> None:
        from perception.azure_kinect import AzureKinect, AzureKinectConfig
        from perception.errors import PerceptionError

        c = self.config
        try:
            kinect = AzureKinect(
                AzureKinectConfig(
                    name=c.name,
                    T_world_camera=c.calibration.T_world_camera,
                    device_id=c.device_id,
                    sync=c.sync,  # type: ignore[arg-type]
                    subordinate_delay_usec=c.subordinate_delay_usec,
                    timeout_ms=c.timeout_ms,
                    color=c.color,
                )
            )
            kinect.connect()
        except PerceptionError as error:
            raise DeviceConnectionError(f"Azure Kinect {c.name!r} (device {c.device_id}): {error}") from None
        self._kinect = kinect

    def _disconnect(self) -> None:
        kinect, self._kinect = self._kinect, None
        if kinect is not None and kinect.is_connected:
            kinect.disconnect()

    def _capture(self) -> Frame:
        from perception.errors import PerceptionError

        try:
            return self._kinect.capture()
        except PerceptionError as error:
            raise CameraError(str(error)) from None
