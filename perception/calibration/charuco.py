"""The ChArUco calibration board: geometry, printable image, detection (OpenCV's aruco module).

Board frame (OpenCV's): origin at the outer top-left corner of the printed board, x along
the `squares_x` columns, y along the `squares_y` rows (down the printed image), z = x * y
into the board; the printed face looks toward -z. Lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import cv2
import numpy as np

from perception.errors import CalibrationError
from perception.frame import CameraIntrinsics

# The pixel convention of the ChArUco detector's corners changed between OpenCV releases
# (4.13 reports a square boundary between pixels 169 and 170 at 169.99, half a pixel off
# the centre-of-pixel convention the intrinsics use; 4.14 at 169.49). The offset is therefore
# measured on the board's own printed image, where every corner's pixel is known exactly.
_OFFSET_IMAGE_PX_PER_M = 1000.0
_OFFSET_IMAGE_MARGIN_PX = 50

DICTIONARIES = {"4x4_50": cv2.aruco.DICT_4X4_50, "5x5_100": cv2.aruco.DICT_5X5_100, "6x6_250": cv2.aruco.DICT_6X6_250}


@dataclass(frozen=True)
class CharucoBoardSpec:
    """A ChArUco board: `squares_x` x `squares_y` squares of `square_length` [m], markers of
    `marker_length` [m] from `dictionary` (a key of `DICTIONARIES`).

    The default (5 x 6 squares of 70 mm, 0.35 x 0.42 m) is read in full by an Azure
    Kinect's 640 x 576 infrared image up to about 1.3 m away and 30 deg of tilt, and in
    part up to 1.6 m (measured on the simulated infrared image, `sim_cell.board_scene`).
    """

    squares_x: int = 5
    squares_y: int = 6
    square_length: float = 0.07
    marker_length: float = 0.052
    dictionary: str = "4x4_50"

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise CalibrationError(
                f"board dictionary {self.dictionary!r} is unknown. Available: {sorted(DICTIONARIES)}"
            )
        if not 0 < self.marker_length < self.square_length:
            raise CalibrationError(
                f"marker_length {self.marker_length} m must be positive and below square_length {self.square_length} m"
            )
        if self.squares_x < 3 or self.squares_y < 3:
            raise CalibrationError(
                f"a ChArUco board needs at least 3 x 3 squares, got {self.squares_x} x {self.squares_y}"
            )

    @property
    def size(self) -> tuple[float, float]:
        """(width along x, height along y) of the board [m]."""
        return self.squares_x * self.square_length, self.squares_y * self.square_length

    @property
    def centre(self) -> np.ndarray:
        """(3,) centre of the board's face in the board frame [m]."""
        w, h = self.size
        return np.array([w / 2, h / 2, 0.0])

    def board(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_length, self.marker_length, dictionary
        )

    def corner_points(self) -> np.ndarray:
        """(N, 3) the inner chessboard corners in the board frame [m], indexed by ChArUco id."""
        return np.asarray(self.board().getChessboardCorners(), dtype=np.float64).reshape(-1, 3)

    def image(self, pixels_per_metre: float = 4000.0) -> np.ndarray:
        """(H, W) uint8 printable image of the whole board, no margin (row 0 at y = 0)."""
        w, h = self.size
        size = (int(round(w * pixels_per_metre)), int(round(h * pixels_per_metre)))
        return self.board().generateImage(size, marginSize=0, borderBits=1)


class BoardDetection(NamedTuple):
    """The board's inner corners found in one image: ids (K,) into `corner_points`, pixels (K, 2)."""

    camera_name: str
    ids: np.ndarray
    pixels: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


def detect_board(
    image: np.ndarray,
    spec: CharucoBoardSpec,
    intrinsics: CameraIntrinsics,
    camera_name: str = "camera",
    min_corners: int = 6,
) -> BoardDetection | None:
    """The ChArUco corners in an (H, W) uint8 image, sub-pixel refined; None when fewer than
    `min_corners` are found (board out of view, too oblique or too far)."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    if image.ndim != 2:
        raise CalibrationError(f"detect_board needs a single-channel (H, W) image, got shape {image.shape}")
    found = _detect_raw(image, spec, intrinsics.K, _distortion(intrinsics))
    if found is None or len(found[0]) < min_corners:
        return None
    ids, pixels = found
    return BoardDetection(camera_name, ids, pixels - detector_offset_px(spec))


def _detect_raw(
    image: np.ndarray, spec: CharucoBoardSpec, K: np.ndarray, distortion: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """(ids (K,), pixels (K, 2)) as OpenCV's detector reports them, in its own pixel convention."""
    params = cv2.aruco.CharucoParameters()
    params.cameraMatrix = K
    params.distCoeffs = distortion
    params.minMarkers = 2
    detector_params = cv2.aruco.DetectorParameters()
    detector_params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.CharucoDetector(spec.board(), params, detector_params)
    corners, ids, _, _ = detector.detectBoard(image)
    if ids is None:
        return None
    return np.asarray(ids, dtype=np.int64).ravel(), np.asarray(corners, dtype=np.float64).reshape(-1, 2)


@lru_cache(maxsize=8)
def detector_offset_px(spec: CharucoBoardSpec) -> float:
    """How far [px] right of and below the centre-of-pixel convention this OpenCV's detector
    reports corners: the mean error on the board's own printed image, rounded to 0.5 px."""
    margin, scale = _OFFSET_IMAGE_MARGIN_PX, _OFFSET_IMAGE_PX_PER_M
    image = np.pad(spec.image(pixels_per_metre=scale), margin, constant_values=255)
    K = np.array([[scale, 0.0, 0.0], [0.0, scale, 0.0], [0.0, 0.0, 1.0]])
    found = _detect_raw(image, spec, K, np.zeros(5))
    if found is None:
        raise CalibrationError(f"OpenCV {cv2.__version__} does not find the board {spec} on its own printed image")
    ids, pixels = found
    # A corner at x [m] lies on the boundary between pixels, at x * scale + margin - 0.5.
    expected = spec.corner_points()[ids, :2] * scale + margin - 0.5
    return float(np.round(2.0 * np.mean(pixels - expected)) / 2.0) + 0.0  # + 0.0: no -0.0


def _distortion(intrinsics: CameraIntrinsics) -> np.ndarray:
    if intrinsics.distortion is None:
        return np.zeros(5)
    return np.asarray(intrinsics.distortion, dtype=np.float64).ravel()


def project_points(points_camera: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """(N, 2) pixels [px] of (N, 3) camera-frame points (OpenCV axes), with the camera's distortion."""
    points = np.ascontiguousarray(points_camera, dtype=np.float64).reshape(-1, 1, 3)
    pixels, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), intrinsics.K, _distortion(intrinsics))
    return pixels.reshape(-1, 2)


def board_pose_pnp(
    detection: BoardDetection, spec: CharucoBoardSpec, intrinsics: CameraIntrinsics
) -> np.ndarray | None:
    """T_camera_board (4, 4) from one detection (iterative PnP); None if it fails."""
    object_points = spec.corner_points()[detection.ids]
    ok, rvec, tvec = cv2.solvePnP(
        object_points, detection.pixels, intrinsics.K, _distortion(intrinsics), flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        return None
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
    return T
