"""Azure Kinect depth capture on pyk4a, producing `Frame`s.

Two devices run in wired master/subordinate sync (the subordinate's depth pulse is
delayed by `subordinate_delay_usec`, at least 160 us, so the two time-of-flight emitters
do not see each other's light), NFOV unbinned depth (640 x 576, 0.5-3.86 m). The active
infrared image comes from the same sensor (`capture_infrared`, for `cell calibrate`).
Orbbec Femto cameras with the K4A wrapper speak the same API. Depth comes
from the device as uint16 millimetres along the optical axis and is returned in metres;
intrinsics and Brown-Conrady distortion come from the device's factory calibration of
the depth camera. The extrinsic T_world_camera is the cell's calibration, passed in.

pyk4a (and Microsoft's Azure Kinect SDK under it) is imported only when a camera
connects, so `perception` imports and tests without them.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Literal

import numpy as np

from perception.errors import CameraError
from perception.frame import CameraIntrinsics, Frame
from perception.infrared_image import InfraredImage

SyncMode = Literal["standalone", "master", "subordinate"]
NFOV_UNBINNED_SIZE = (576, 640)  # (H, W) [px]
MIN_SUBORDINATE_DELAY_USEC = 160


def _import_pyk4a() -> ModuleType:
    try:
        return importlib.import_module("pyk4a")
    except ImportError as error:
        raise CameraError(
            f"the Azure Kinect needs pyk4a and Microsoft's Azure Kinect SDK, which are not installed ({error}). "
            "Install the SDK, then `pip install pyk4a` (or the project's `kinect` extra)."
        ) from None


@dataclass(frozen=True)
class AzureKinectConfig:
    """One Azure Kinect: which device, its role in the sync chain and its pose in the cell.

    The one description of a Kinect's settings: the cell's camera backend
    (`cell.backends.azure_kinect_camera.AzureKinectCameraConfig`) extends this class
    rather than copying its fields.

    device_id: index among connected devices; sync: "standalone", "master" or
    "subordinate"; subordinate_delay_usec: depth delay of a subordinate [us];
    T_world_camera: (4, 4) extrinsic of the depth camera (OpenCV axes);
    timeout_ms: how long `capture` waits for a frame; color: also return the colour
    image re-projected into the depth camera.
    """

    name: str
    T_world_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    device_id: int = 0
    sync: SyncMode = "standalone"
    subordinate_delay_usec: int = MIN_SUBORDINATE_DELAY_USEC
    timeout_ms: int = 1000
    color: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.device_id, bool) or not isinstance(self.device_id, int) or self.device_id < 0:
            raise CameraError(f"camera {self.name!r}: device_id must be an index >= 0, got {self.device_id!r}")
        if self.sync not in ("standalone", "master", "subordinate"):
            raise CameraError(
                f"camera {self.name!r}: sync is {self.sync!r}. Allowed: ['standalone', 'master', 'subordinate']"
            )
        if self.sync == "subordinate" and self.subordinate_delay_usec < MIN_SUBORDINATE_DELAY_USEC:
            raise CameraError(
                f"camera {self.name!r}: subordinate_delay_usec {self.subordinate_delay_usec} < "
                f"{MIN_SUBORDINATE_DELAY_USEC} us; two depth cameras would interfere"
            )
        T = np.asarray(self.T_world_camera, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CameraError(f"camera {self.name!r}: T_world_camera must be a finite (4, 4) matrix")
        object.__setattr__(self, "T_world_camera", T)


class AzureKinect:
    """One Azure Kinect depth camera. Use `connect()` / `disconnect()` or `with`."""

    def __init__(self, config: AzureKinectConfig) -> None:
        self.config = config
        self._device = None
        self._pyk4a: ModuleType | None = None
        self._intrinsics: CameraIntrinsics | None = None

    @property
    def is_connected(self) -> bool:
        return self._device is not None

    def _device_config(self, pyk4a: ModuleType):
        sync = {
            "standalone": pyk4a.WiredSyncMode.STANDALONE,
            "master": pyk4a.WiredSyncMode.MASTER,
            "subordinate": pyk4a.WiredSyncMode.SUBORDINATE,
        }[self.config.sync]
        return pyk4a.Config(
            color_resolution=pyk4a.ColorResolution.RES_720P if self.config.color else pyk4a.ColorResolution.OFF,
            depth_mode=pyk4a.DepthMode.NFOV_UNBINNED,
            camera_fps=pyk4a.FPS.FPS_30,
            synchronized_images_only=self.config.color,
            wired_sync_mode=sync,
            subordinate_delay_off_master_usec=self.config.subordinate_delay_usec
            if self.config.sync == "subordinate"
            else 0,
        )

    def connect(self) -> None:
        """Open and start the device, and read its depth calibration."""
        if self.is_connected:
            raise CameraError(f"camera {self.config.name!r} is already connected")
        pyk4a = _import_pyk4a()
        device = pyk4a.PyK4A(config=self._device_config(pyk4a), device_id=self.config.device_id)
        try:
            device.start()
            calibration = device.calibration
            K = np.asarray(calibration.get_camera_matrix(pyk4a.CalibrationType.DEPTH), dtype=np.float64)
            distortion = np.asarray(
                calibration.get_distortion_coefficients(pyk4a.CalibrationType.DEPTH), dtype=np.float64
            ).ravel()
        except pyk4a.K4AException as error:
            raise CameraError(
                f"camera {self.config.name!r} (device {self.config.device_id}) did not start: {error}"
            ) from None
        h, w = NFOV_UNBINNED_SIZE
        self._intrinsics = CameraIntrinsics(w, h, K[0, 0], K[1, 1], K[0, 2], K[1, 2], distortion)
        self._device, self._pyk4a = device, pyk4a

    def disconnect(self) -> None:
        if not self.is_connected:
            raise CameraError(f"camera {self.config.name!r} is not connected")
        device, self._device = self._device, None
        try:
            device.stop()
        except self._pyk4a.K4AException as error:
            raise CameraError(f"camera {self.config.name!r} did not stop cleanly: {error}") from None

    def __enter__(self) -> AzureKinect:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        if self.is_connected:
            self.disconnect()

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            raise CameraError(f"camera {self.config.name!r} is not connected; its calibration is read on connect()")
        return self._intrinsics

    def _next_capture(self):
        if not self.is_connected:
            raise CameraError(f"camera {self.config.name!r} is not connected")
        pyk4a = self._pyk4a
        try:
            return self._device.get_capture(timeout=self.config.timeout_ms)
        except pyk4a.K4ATimeoutException:
            raise CameraError(f"camera {self.config.name!r}: no frame within {self.config.timeout_ms} ms") from None
        except pyk4a.K4AException as error:
            raise CameraError(f"camera {self.config.name!r}: capture failed: {error}") from None

    def _checked_image(self, image, what: str) -> np.ndarray:
        if image is None:
            raise CameraError(f"camera {self.config.name!r}: the capture holds no {what} image")
        image = np.asarray(image)
        if image.shape != NFOV_UNBINNED_SIZE:
            raise CameraError(
                f"camera {self.config.name!r}: {what} image is {image.shape[1]} x {image.shape[0]} px, "
                f"NFOV unbinned gives {NFOV_UNBINNED_SIZE[1]} x {NFOV_UNBINNED_SIZE[0]}"
            )
        return image

    def capture(self) -> Frame:
        """The next depth frame [m] (0 = no reading), with the device timestamp [s]."""
        capture = self._next_capture()
        depth = self._checked_image(capture.depth, "depth")
        color = None
        if self.config.color and capture.transformed_color is not None:
            color = np.ascontiguousarray(np.asarray(capture.transformed_color)[..., 2::-1])  # BGRA -> RGB
        return Frame(
            depth=depth.astype(np.float32) / 1000.0,
            intrinsics=self.intrinsics,
            T_world_camera=self.config.T_world_camera,
            camera_name=self.config.name,
            timestamp=capture.depth_timestamp_usec * 1e-6,
            color=color,
        )

    def capture_infrared(self) -> InfraredImage:
        """The next active-infrared image (uint16 brightness as float32), in the depth camera's geometry."""
        capture = self._next_capture()
        ir = self._checked_image(capture.ir, "infrared")
        return InfraredImage(
            ir.astype(np.float32), self.intrinsics, self.config.name, capture.depth_timestamp_usec * 1e-6
        )


class AzureKinectPair:
    """Two synchronised Azure Kinects: the first is master, the second subordinate.

    Starts the subordinate before the master (the master's sync pulse starts both), stops
    in reverse, and captures one frame from each.
    """

    def __init__(self, configs: Sequence[AzureKinectConfig]) -> None:
        if len(configs) != 2:
            raise CameraError(f"an AzureKinectPair needs exactly 2 camera configs, got {len(configs)}")
        roles = [c.sync for c in configs]
        if roles != ["master", "subordinate"]:
            raise CameraError(
                f"an AzureKinectPair needs sync roles ['master', 'subordinate'] in that order, got {roles}"
            )
        if configs[0].device_id == configs[1].device_id:
            raise CameraError(f"both cameras use device_id {configs[0].device_id}; give them different devices")
        self.master, self.subordinate = AzureKinect(configs[0]), AzureKinect(configs[1])

    @property
    def is_connected(self) -> bool:
        return self.master.is_connected and self.subordinate.is_connected

    def connect(self) -> None:
        self.subordinate.connect()
        try:
            self.master.connect()
        except CameraError:
            self.subordinate.disconnect()
            raise

    def disconnect(self) -> None:
        try:
            self.master.disconnect()
        finally:
            self.subordinate.disconnect()

    def __enter__(self) -> AzureKinectPair:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        if self.is_connected:
            self.disconnect()

    def capture(self) -> list[Frame]:
        """[master frame, subordinate frame]: the order `register_object` expects (reference first)."""
        return [self.master.capture(), self.subordinate.capture()]
