"""A camera that replays a recorded capture folder (`perception.capture` format)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from cell.errors import CameraError, HardwareConfigError
from cell.hardware.camera import Camera, CameraDeviceConfig
from perception.capture import read_capture
from perception.frame import Frame


@dataclass(frozen=True)
class RecordedCameraConfig(CameraDeviceConfig):
    """Replay camera `camera_name` (default: this camera's `name`) from `folder`.

    use_cell_extrinsics: replace the recorded T_world_camera with the cell file's
    (for a capture recorded before the cameras were re-calibrated).
    """

    kind: str = "recorded"
    folder: str = ""
    camera_name: str = ""
    use_cell_extrinsics: bool = False

    def __post_init__(self) -> None:
        if not self.folder:
            raise HardwareConfigError(f"recorded camera {self.name!r} needs `folder` (a capture folder)")


class RecordedCamera(Camera):
    """Returns the recorded frame of its camera on every `capture()`, with a fresh timestamp count."""

    config: RecordedCameraConfig

    def __init__(self, config: RecordedCameraConfig) -> None:
        super().__init__(config)
        self._frame: Frame | None = None
        self.captures = 0

    def _connect(self) -> None:
        folder = Path(self.config.folder)
        frames = read_capture(folder)
        wanted = self.config.camera_name or self.config.name
        by_name = {frame.camera_name: frame for frame in frames}
        if wanted not in by_name:
            raise CameraError(f"capture {str(folder)!r} has no camera {wanted!r}. Cameras in it: {sorted(by_name)}")
        frame = by_name[wanted]
        if self.config.use_cell_extrinsics:
            if self.config.calibration is None:
                raise HardwareConfigError(
                    f"recorded camera {self.name!r}: use_cell_extrinsics needs the cell's calibration"
                )
            frame = dataclasses.replace(frame, T_world_camera=self.config.calibration.T_world_camera)
        if frame.camera_name != self.name:
            frame = dataclasses.replace(frame, camera_name=self.name)
        self._frame = frame

    def _disconnect(self) -> None:
        self._frame = None

    def _capture(self) -> Frame:
        if self._frame is None:
            self.require_connected()
        self.captures += 1
        return self._frame  # type: ignore[return-value]
