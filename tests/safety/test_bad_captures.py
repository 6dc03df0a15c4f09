"""Issue 12 item 8: a capture folder is read only if it is what it says.

Today: the version is never checked, a repeated or copied camera is accepted (and
registers against itself with ICP fitness 1.0), `"depth": "../../x.png"` reads a file
outside the folder, and a `depth_scale` or `timestamp` of the wrong type is a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cell.cli import main
from perception import CaptureError
from perception.capture import read_capture, write_capture
from perception.frame import CameraIntrinsics, Frame


def _frame(name: str, seed: int) -> Frame:
    rng = np.random.default_rng(seed)
    depth_mm = rng.integers(500, 4000, size=(48, 64)).astype(np.float64)
    T = np.eye(4)
    T[:3, 3] = (0.0, 1.0 + 0.1 * seed, 0.9)
    return Frame(
        depth=(depth_mm / 1000.0).astype(np.float32),
        intrinsics=CameraIntrinsics(64, 48, 44.0, 45.0, 31.5, 23.5),
        T_world_camera=T,
        camera_name=name,
        timestamp=1.5,
    )


@pytest.fixture()
def capture(tmp_path) -> Path:
    folder = tmp_path / "capture"
    write_capture(folder, [_frame("cam_a", 1), _frame("cam_b", 2)])
    assert len(read_capture(folder)) == 2
    return folder


def _edit(path: Path, **changes) -> None:
    record = json.loads(path.read_text())
    record.update(changes)
    path.write_text(json.dumps(record))


def _refused(folder: Path, capsys, *words: str) -> None:
    with pytest.raises(CaptureError) as caught:
        read_capture(folder)
    for word in words:
        assert word in str(caught.value), caught.value
    assert main(["perceive", "--frames", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(word in err for word in words), err


@pytest.mark.parametrize("version", [2, "1", None, 1.0, True])
def test_a_capture_of_another_version_is_refused(capture, capsys, version):
    manifest = capture / "capture.json"
    record = json.loads(manifest.read_text())
    if version is None:
        del record["version"]
    else:
        record["version"] = version
    manifest.write_text(json.dumps(record))
    _refused(capture, capsys, "version")


def test_a_camera_listed_twice_is_refused(capture, capsys):
    _edit(capture / "capture.json", cameras=["cam_a", "cam_a"])
    _refused(capture, capsys, "more than once", "cam_a")


def test_a_byte_copy_of_the_first_camera_is_refused(capture, capsys):
    (capture / "cam_b_depth.png").write_bytes((capture / "cam_a_depth.png").read_bytes())
    _refused(capture, capsys, "identical depth images")


def test_a_numerically_identical_copy_is_refused(capture, capsys):
    pixels = np.array(Image.open(capture / "cam_a_depth.png"))
    Image.fromarray(pixels).save(capture / "cam_b_depth.png", compress_level=0)  # other bytes, same depth
    assert (capture / "cam_b_depth.png").read_bytes() != (capture / "cam_a_depth.png").read_bytes()
    _refused(capture, capsys, "identical depth images")


def test_a_second_camera_pointing_at_the_first_ones_file_is_refused(capture, capsys):
    _edit(capture / "cam_b.json", depth="cam_a_depth.png")
    _refused(capture, capsys, "identical depth images")


def test_a_copied_camera_pose_is_refused(capture, capsys):
    pose = json.loads((capture / "cam_a.json").read_text())["T_world_camera"]
    _edit(capture / "cam_b.json", T_world_camera=pose)
    _refused(capture, capsys, "same pose")


def test_a_camera_file_naming_another_camera_is_refused(capture, capsys):
    _edit(capture / "cam_b.json", camera_name="cam_a")
    _refused(capture, capsys, "camera_name is 'cam_a'")


@pytest.mark.parametrize("key", ["depth", "color"])
@pytest.mark.parametrize("where", ["../../outside.png", "/abs/outside.png", "sub/../../outside.png"])
def test_files_outside_the_folder_are_never_read(capture, capsys, key, where):
    outside = capture.parent.parent / "outside.png"
    Image.fromarray(np.full((48, 64), 1000, dtype=np.uint16)).save(outside)
    _edit(capture / "cam_a.json", **{key: where if not where.startswith("/") else str(outside)})
    _refused(capture, capsys, "outside the capture folder")


@pytest.mark.parametrize(
    "key, value",
    [("depth_scale", "1000"), ("depth_scale", [1000]), ("depth_scale", True), ("depth_scale", None),
     ("timestamp", "noon"), ("timestamp", {"s": 1}), ("timestamp", float("nan")), ("depth", 5)],
)  # fmt: skip
def test_values_of_the_wrong_type_are_named(capture, capsys, key, value):
    _edit(capture / "cam_a.json", **{key: value})
    _refused(capture, capsys, key)
