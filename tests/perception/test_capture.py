"""Capture folder round trip and every way a capture can be bad."""

from __future__ import annotations

import json
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from PIL import Image

from perception import CaptureError
from perception.capture import read_capture, write_capture
from perception.frame import CameraIntrinsics, Frame


def _frame(name: str = "cam_a", distortion=None, color: bool = True) -> Frame:
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # each camera its own view
    depth_mm = rng.integers(0, 4000, size=(48, 64)).astype(np.float64)
    depth_mm[rng.random(depth_mm.shape) < 0.2] = 0
    T = np.eye(4)
    T[:3, 3] = (0.05, 1.15, 0.95) + rng.uniform(-0.1, 0.1, 3)
    return Frame(
        depth=(depth_mm / 1000.0).astype(np.float32),
        intrinsics=CameraIntrinsics(64, 48, 44.0, 45.0, 31.5, 23.5, distortion),
        T_world_camera=T,
        camera_name=name,
        timestamp=12.5,
        color=rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8) if color else None,
    )


def test_round_trip_is_exact_to_the_millimetre(tmp_path: Path) -> None:
    frames = [_frame("cam_a", distortion=np.array([0.1, -0.02, 0.001, 0.002, 0.0])), _frame("cam_b", color=False)]
    write_capture(tmp_path, frames)
    back = read_capture(tmp_path)
    assert [f.camera_name for f in back] == ["cam_a", "cam_b"]
    for original, read in zip(frames, back):
        assert np.array_equal(np.rint(read.depth * 1000), np.rint(original.depth * 1000))
        assert np.abs(read.depth - original.depth).max() < 1e-6
        assert np.array_equal(read.T_world_camera, original.T_world_camera)
        assert read.intrinsics.K.tolist() == original.intrinsics.K.tolist()
        assert read.timestamp == original.timestamp
    assert np.array_equal(back[0].color, frames[0].color)
    assert back[1].color is None
    assert np.allclose(back[0].intrinsics.distortion, frames[0].intrinsics.distortion)
    assert back[1].intrinsics.distortion is None


def test_depth_is_rounded_to_whole_millimetres(tmp_path: Path) -> None:
    frame = _frame(color=False)
    depth = frame.depth.copy()
    depth[0, 0] = 1.2344  # -> 1234 mm
    depth[0, 1] = 1.2346  # -> 1235 mm
    write_capture(tmp_path, [replace(frame, depth=depth)])
    read = read_capture(tmp_path)[0]
    assert read.depth[0, 0] == pytest.approx(1.234) and read.depth[0, 1] == pytest.approx(1.235)


def test_camera_json_is_open3d_intrinsics(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame()])
    intrinsic = o3d.io.read_pinhole_camera_intrinsic(str(tmp_path / "cam_a.json"))
    assert (intrinsic.width, intrinsic.height) == (64, 48)
    assert np.allclose(intrinsic.intrinsic_matrix, [[44.0, 0, 31.5], [0, 45.0, 23.5], [0, 0, 1]])
    manifest = json.loads((tmp_path / "capture.json").read_text())
    assert manifest["cameras"] == ["cam_a"]


def test_missing_camera_file_is_named(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame("cam_a"), _frame("cam_b")])
    (tmp_path / "cam_b_depth.png").unlink()
    with pytest.raises(CaptureError, match="cam_b_depth.png.*missing"):
        read_capture(tmp_path)
    (tmp_path / "cam_a.json").unlink()
    with pytest.raises(CaptureError, match="cam_a.json.*missing"):
        read_capture(tmp_path)


def test_missing_folder_and_manifest(tmp_path: Path) -> None:
    with pytest.raises(CaptureError, match="does not exist"):
        read_capture(tmp_path / "nowhere")
    with pytest.raises(CaptureError, match="capture.json.*missing"):
        read_capture(tmp_path)


def test_unreadable_files_are_named(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame()])
    (tmp_path / "cam_a_depth.png").write_bytes(b"not a png at all")
    with pytest.raises(CaptureError, match="cam_a_depth.png.*not a readable PNG"):
        read_capture(tmp_path)
    (tmp_path / "cam_a.json").write_text("{ broken")
    with pytest.raises(CaptureError, match="cam_a.json.*not readable JSON"):
        read_capture(tmp_path)


def test_eight_bit_depth_is_refused(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame()])
    Image.fromarray(np.full((48, 64), 7, dtype=np.uint8)).save(tmp_path / "cam_a_depth.png")
    with pytest.raises(CaptureError, match="16-bit"):
        read_capture(tmp_path)


def test_intrinsics_of_another_image_size(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame()])
    path = tmp_path / "cam_a.json"
    record = json.loads(path.read_text())
    record["width"], record["height"] = 640, 576
    path.write_text(json.dumps(record))
    with pytest.raises(CaptureError, match=r"64 x 48 px but .*cam_a.json.* says 640 x 576 px"):
        read_capture(tmp_path)


def test_all_zero_depth(tmp_path: Path) -> None:
    frame = _frame()
    write_capture(tmp_path, [replace(frame, depth=np.zeros_like(frame.depth))])
    with pytest.raises(CaptureError, match="cam_a.*all zero"):
        read_capture(tmp_path)


def test_bad_extrinsic_is_refused(tmp_path: Path) -> None:
    write_capture(tmp_path, [_frame()])
    path = tmp_path / "cam_a.json"
    record = json.loads(path.read_text())
    record["T_world_camera"][0][0] = 2.0  # not a rotation
    path.write_text(json.dumps(record))
    with pytest.raises(CaptureError, match="not a rotation matrix"):
        read_capture(tmp_path)
