"""The camera interface: one depth `Frame` in the cell frame per `capture()`."""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

from cell.errors import CameraError
from cell.hardware.device import Device
from perception.depth_correction import DepthCorrection
from perception.frame import Frame
from robots.cell_config import CameraConfig


@dataclass(frozen=True)
class CameraDeviceConfig:
    """Fields every camera backend has. `kind` picks the backend in `make_camera`.

    name: the camera's name in the cell file (its intrinsics and extrinsics live there).
    min_valid_fraction: a frame with fewer valid depth pixels than this counts as empty.
    calibration: the cell file's `robots.cell_config.CameraConfig` for this camera
    (intrinsics, T_world_camera), filled in by `BimanualCell.from_hardware_table`.
    """

    name: str = "camera"
    kind: str = ""
    min_valid_fraction: float = 0.01
    calibration: CameraConfig | None = field(default=None, repr=False, compare=False)


def calibrated_depth(frame: Frame, calibration: CameraConfig | None) -> Frame:
    """`frame` with the depth correction `cell calibrate` measured for its camera removed
    (`calibration`: the camera's `robots.cell_config.CameraConfig`, or None: as it is)."""
    correction = getattr(calibration, "depth_correction", (1.0, 0.0))
    if tuple(correction) == (1.0, 0.0):
        return frame
    return DepthCorrection(*correction).apply(frame)


class Camera(Device):
    """One depth camera. Backends implement `_capture`."""

    def __init__(self, config: CameraDeviceConfig) -> None:
        super().__init__(config.name)
        self.config = config

    @abc.abstractmethod
    def _capture(self) -> Frame: ...

    @property
    def connect_order(self) -> int:
        """Cameras with a lower value are connected first (a sync subordinate before its master)."""
        return 0

    def capture(self) -> Frame:
        """One depth frame, its depth corrected by the cell file's calibration (the device
        and a recorded capture give raw depth). Raises `CameraError` when it has (almost) no depth."""
        self.require_connected()
        frame = calibrated_depth(self._capture(), self.config.calibration)
        valid = float(frame.valid.mean())
        if valid < self.config.min_valid_fraction:
            raise CameraError(
                f"camera {self.name!r} returned a frame with {100 * valid:.2f}% valid depth pixels "
                f"(needs at least {100 * self.config.min_valid_fraction:.2f}%): is it covered, unplugged or overexposed?"
            )
        return frame
