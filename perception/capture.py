"""The on-disk capture format: one folder, one set of files per camera.

Recorded real captures and simulated ones travel the same way::

    capture_dir/
      capture.json              {"format": "bigrasp-capture", "version": 1,
                                 "cameras": ["kinect_left", "kinect_right"]}
      <name>_depth.png          16-bit grey PNG, depth along the optical axis in
                                millimetres (uint16), 0 = no reading
      <name>_color.png          optional 8-bit RGB PNG of the same size
      <name>.json               the camera (see below)

`<name>.json` starts with the three keys Open3D's `PinholeCameraIntrinsic` JSON has, so
`open3d.io.read_pinhole_camera_intrinsic("<name>.json")` reads it as it is:

    {
      "width": 640, "height": 576,                 # [px], must match the depth PNG
      "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1],   # K, column-major
      "camera_name": "kinect_left",
      "timestamp": 0.0,                            # [s]
      "T_world_camera": [[...], [...], [...], [...]],  # 4x4 row-major, cell frame,
                                                   # OpenCV camera axes (z fwd, y down)
      "distortion": [k1, k2, p1, p2, k3, k4, k5, k6] or null,   # OpenCV order
      "depth_scale": 1000.0,                       # PNG units per metre
      "depth": "kinect_left_depth.png",
      "color": "kinect_left_color.png" or null
    }

The order of `capture.json["cameras"]` is the order of the frames: the first camera is the
reference the others are registered against.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError

from perception.errors import CaptureError
from perception.frame import CameraIntrinsics, Frame

CAPTURE_FILE = "capture.json"
CAPTURE_FORMAT = "bigrasp-capture"
CAPTURE_VERSION = 1
DEPTH_SCALE = 1000.0  # PNG units per metre (millimetres)
_MAX_DEPTH_MM = np.iinfo(np.uint16).max


def depth_file(name: str) -> str:
    return f"{name}_depth.png"


def color_file(name: str) -> str:
    return f"{name}_color.png"


def camera_file(name: str) -> str:
    return f"{name}.json"


def intrinsics_to_json(intrinsics: CameraIntrinsics) -> dict[str, Any]:
    """Open3D PinholeCameraIntrinsic JSON: width, height and K column-major."""
    return {
        "width": int(intrinsics.width),
        "height": int(intrinsics.height),
        "intrinsic_matrix": [float(v) for v in intrinsics.K.T.reshape(-1)],
    }


def intrinsics_from_json(raw: dict[str, Any], distortion: Any, where: str) -> CameraIntrinsics:
    """Parse Open3D-style intrinsics (and an optional distortion list) read from `where`."""
    try:
        width, height = raw["width"], raw["height"]
        K = np.asarray(raw["intrinsic_matrix"], dtype=np.float64).reshape(3, 3).T  # column-major
    except (KeyError, TypeError, ValueError) as error:
        raise CaptureError(
            f"{where}: intrinsics need 'width', 'height' and 'intrinsic_matrix' (9 numbers, column-major): {error}"
        ) from None
    if type(width) is not int or type(height) is not int or width <= 0 or height <= 0:
        raise CaptureError(f"{where}: width and height must be positive integers [px], got {width!r} x {height!r}")
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise CaptureError(f"{where}: intrinsic_matrix must be finite with fx, fy > 0, got {K.tolist()}")
    coefficients = None
    if distortion is not None:
        try:
            coefficients = np.asarray(distortion, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise CaptureError(f"{where}: distortion must be a list of numbers or null, got {distortion!r}") from None
        if coefficients.size not in (4, 5, 8) or not np.all(np.isfinite(coefficients)):
            raise CaptureError(
                f"{where}: distortion must have 4, 5 or 8 finite numbers (k1, k2, p1, p2[, k3[, k4, k5, k6]]), "
                f"got {coefficients.size}"
            )
    return CameraIntrinsics(
        width=width, height=height, fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], distortion=coefficients
    )


def _check_name(name: str) -> None:
    if not name or any(c in name for c in "/\\\0") or name.startswith("."):
        raise CaptureError(f"camera name {name!r} cannot be used as a file name; use letters, digits, '_' or '-'")


def write_capture(folder: str | Path, frames: Sequence[Frame]) -> Path:
    """Write `frames` as a capture folder (created if needed); returns the folder.

    Depth is rounded to whole millimetres; depths beyond 65.535 m are stored as 0 (invalid).
    """
    folder = Path(folder)
    if len(frames) == 0:
        raise CaptureError("write_capture needs at least one frame, got none")
    names = [frame.camera_name for frame in frames]
    if len(set(names)) != len(names):
        raise CaptureError(f"camera names must be unique within a capture, got {names}")
    folder.mkdir(parents=True, exist_ok=True)
    for frame in frames:
        _check_name(frame.camera_name)
        depth_mm = np.rint(frame.depth.astype(np.float64) * DEPTH_SCALE)
        depth_mm[(depth_mm < 0) | (depth_mm > _MAX_DEPTH_MM)] = 0
        Image.fromarray(depth_mm.astype(np.uint16)).save(folder / depth_file(frame.camera_name))
        color_name = None
        if frame.color is not None:
            color_name = color_file(frame.camera_name)
            Image.fromarray(np.ascontiguousarray(frame.color, dtype=np.uint8)).save(folder / color_name)
        distortion = frame.intrinsics.distortion
        record = {
            **intrinsics_to_json(frame.intrinsics),
            "camera_name": frame.camera_name,
            "timestamp": float(frame.timestamp),
            "T_world_camera": frame.T_world_camera.tolist(),
            "distortion": None if distortion is None else [float(c) for c in np.ravel(distortion)],
            "depth_scale": DEPTH_SCALE,
            "depth": depth_file(frame.camera_name),
            "color": color_name,
        }
        (folder / camera_file(frame.camera_name)).write_text(json.dumps(record, indent=2))
    manifest = {"format": CAPTURE_FORMAT, "version": CAPTURE_VERSION, "cameras": names}
    (folder / CAPTURE_FILE).write_text(json.dumps(manifest, indent=2))
    return folder


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise CaptureError(f"capture file {str(path)!r} is missing")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CaptureError(f"capture file {str(path)!r} is not readable JSON: {error}") from None


def _read_png(path: Path) -> np.ndarray:
    if not path.is_file():
        raise CaptureError(f"capture file {str(path)!r} is missing")
    try:
        with Image.open(path) as image:
            image.load()
            return np.array(image)
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as error:
        raise CaptureError(f"capture file {str(path)!r} is not a readable PNG image: {error}") from None


def _read_depth(path: Path, scale: float) -> np.ndarray:
    raw = _read_png(path)
    if raw.ndim != 2 or not np.issubdtype(raw.dtype, np.integer) or raw.dtype == np.uint8:
        raise CaptureError(
            f"depth image {str(path)!r} must be a single-channel 16-bit PNG in millimetres, "
            f"got dtype {raw.dtype} with shape {raw.shape}"
        )
    return (raw.astype(np.float64) / scale).astype(np.float32)


def read_camera(folder: str | Path, name: str) -> Frame:
    """Read one camera `name` of the capture in `folder` as a `Frame`."""
    folder = Path(folder)
    _check_name(name)
    json_path = folder / camera_file(name)
    record = _read_json(json_path)
    if not isinstance(record, dict):
        raise CaptureError(f"capture file {str(json_path)!r} must hold a JSON object")
    where = repr(str(json_path))
    intrinsics = intrinsics_from_json(record, record.get("distortion"), where)
    try:
        T = np.asarray(record["T_world_camera"], dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise CaptureError(f"{where}: needs 'T_world_camera', a 4x4 list of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not np.allclose(T[3], [0, 0, 0, 1]):
        raise CaptureError(f"{where}: T_world_camera must be a finite 4x4 rigid transform, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise CaptureError(f"{where}: the rotation part of T_world_camera is not a rotation matrix")
    scale = _number(record, "depth_scale", DEPTH_SCALE, where, "PNG units per metre")
    if not scale > 0:
        raise CaptureError(f"{where}: depth_scale must be positive (PNG units per metre), got {scale!r}")
    timestamp = _number(record, "timestamp", 0.0, where, "[s]")
    recorded_name = record.get("camera_name", name)
    if recorded_name != name:
        raise CaptureError(f"{where}: camera_name is {recorded_name!r}, but the file belongs to camera {name!r}")
    depth_path = _file_in_folder(folder, record, "depth", depth_file(name), where)
    depth = _read_depth(depth_path, scale)
    expected = (intrinsics.height, intrinsics.width)
    if depth.shape != expected:
        raise CaptureError(
            f"camera {name!r}: depth image {str(depth_path)!r} is {depth.shape[1]} x {depth.shape[0]} px but "
            f"{where} says {intrinsics.width} x {intrinsics.height} px"
        )
    if not np.any(depth > 0):
        raise CaptureError(f"camera {name!r}: depth image {str(depth_path)!r} is all zero (no valid reading)")
    color = None
    if record.get("color"):
        color_path = _file_in_folder(folder, record, "color", None, where)
        color = _read_png(color_path)
        if color.ndim != 3 or color.shape[:2] != expected or color.shape[2] < 3:
            raise CaptureError(
                f"camera {name!r}: colour image {str(color_path)!r} must be RGB {intrinsics.width} x "
                f"{intrinsics.height} px, got shape {color.shape}"
            )
        color = np.ascontiguousarray(color[..., :3], dtype=np.uint8)
    return Frame(
        depth=depth,
        intrinsics=intrinsics,
        T_world_camera=T,
        camera_name=name,
        timestamp=timestamp,
        color=color,
    )


def _number(record: dict[str, Any], key: str, default: float, where: str, unit: str) -> float:
    """`record[key]` as a finite float; a string, bool, list or NaN is refused by name."""
    value = record.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise CaptureError(f"{where}: {key} must be a finite number ({unit}), got {value!r}")
    return float(value)


def _file_in_folder(folder: Path, record: dict[str, Any], key: str, default: str | None, where: str) -> Path:
    """The file `record[key]` names, which must lie inside the capture `folder`."""
    relative = record.get(key) or default
    if not isinstance(relative, str):
        raise CaptureError(f"{where}: {key} must be a file name in the capture folder, got {relative!r}")
    path = folder / relative
    if Path(relative).is_absolute() or not path.resolve().is_relative_to(folder.resolve()):
        raise CaptureError(
            f"{where}: {key} file {relative!r} lies outside the capture folder {str(folder)!r}; "
            "a capture reads only its own files"
        )
    return path


def read_capture(folder: str | Path) -> list[Frame]:
    """Read every camera of the capture folder, in the order `capture.json` lists them."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CaptureError(f"capture folder {str(folder)!r} does not exist")
    manifest = _read_json(folder / CAPTURE_FILE)
    cameras = manifest.get("cameras") if isinstance(manifest, dict) else None
    if not isinstance(cameras, list) or not cameras or not all(isinstance(c, str) for c in cameras):
        raise CaptureError(
            f'{str(folder / CAPTURE_FILE)!r} must hold {{"cameras": [names...]}} with at least one camera name'
        )
    if manifest.get("format", CAPTURE_FORMAT) != CAPTURE_FORMAT:
        raise CaptureError(
            f"{str(folder / CAPTURE_FILE)!r} has format {manifest.get('format')!r}; expected {CAPTURE_FORMAT!r}"
        )
    version = manifest.get("version")
    if type(version) is not int or version != CAPTURE_VERSION:
        raise CaptureError(
            f"{str(folder / CAPTURE_FILE)!r} has version {version!r}; this reader reads version {CAPTURE_VERSION}"
        )
    repeated = sorted({c for c in cameras if cameras.count(c) > 1})
    if repeated:
        raise CaptureError(f"{str(folder / CAPTURE_FILE)!r} lists camera(s) {repeated} more than once: {cameras}")
    frames = [read_camera(folder, name) for name in cameras]
    check_distinct_views(frames)
    return frames


def check_distinct_views(frames: Sequence[Frame]) -> None:
    """Refuse two frames that are one view twice: the same depth pixels or the same camera pose.

    A copied camera file registers against itself perfectly (ICP fitness 1.0) and hides
    that the second view is missing.
    """
    for i, first in enumerate(frames):
        for second in frames[i + 1 :]:
            pair = f"cameras {first.camera_name!r} and {second.camera_name!r}"
            if first.depth.shape == second.depth.shape and np.array_equal(first.depth, second.depth):
                raise CaptureError(f"{pair} have identical depth images: one is a copy of the other, not a second view")
            if np.allclose(first.T_world_camera, second.T_world_camera, atol=1e-9):
                raise CaptureError(f"{pair} have the same pose T_world_camera: a copied camera file, not a second view")
