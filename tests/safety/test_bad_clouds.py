"""Issue 12 item 8: bad cloud files are refused with a message, never used as an object.

Today's readers filled a cut PLY with (0, 0, 0) points, read half a cut XYZ, and gave a
traceback for a cut or garbage .npy.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest

from cell.cli import main
from perception.cloud_file import read_cloud_file
from perception.errors import CloudFileError


def _points(n: int = 2048) -> np.ndarray:
    return np.random.default_rng(0).uniform(-0.3, 0.3, (n, 3)) + (0.0, 0.0, 0.35)


def _write_open3d(path: Path, points: np.ndarray, ascii: bool = False, compressed: bool = False) -> Path:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(np.tile((0.0, 0.0, 1.0), (len(points), 1)))
    cloud.colors = o3d.utility.Vector3dVector(np.full((len(points), 3), 0.5))
    assert o3d.io.write_point_cloud(str(path), cloud, write_ascii=ascii, compressed=compressed)
    return path


def _cut_in_half(path: Path) -> Path:
    data = path.read_bytes()
    cut = path.with_name("cut_" + path.name)
    cut.write_bytes(data[: len(data) // 2])
    return cut


def _refused(capsys, argv: list[str], *words: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error:" in err
    for word in words:
        assert word in err, err
    return err


@pytest.mark.parametrize(
    "name, ascii, compressed",
    [("a.ply", True, False), ("b.ply", False, False), ("a.pcd", True, False), ("b.pcd", False, False),
     ("z.pcd", False, True), ("c.xyz", True, False), ("c.xyzn", True, False), ("c.xyzrgb", True, False),
     ("c.pts", True, False)],
)  # fmt: skip
def test_every_format_reads_back_what_open3d_wrote(tmp_path, name, ascii, compressed):
    path = _write_open3d(tmp_path / name, _points(), ascii, compressed)
    expected = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    np.testing.assert_array_equal(read_cloud_file(path), expected)
    np.testing.assert_allclose(read_cloud_file(path), _points(), atol=1e-6)


@pytest.mark.parametrize("name, ascii", [("a.ply", True), ("b.ply", False), ("a.pcd", True), ("b.pcd", False),
                                         ("z.pcd", False), ("c.xyz", True), ("c.pts", True)])  # fmt: skip
def test_a_cut_file_is_refused_as_truncated(tmp_path, name, ascii):
    path = _cut_in_half(_write_open3d(tmp_path / name, _points(), ascii, compressed=name.startswith("z")))
    with pytest.raises(CloudFileError, match="truncated"):
        read_cloud_file(path)


def test_cell_grasp_refuses_a_truncated_ply(tmp_path, capsys):
    path = _cut_in_half(_write_open3d(tmp_path / "object.ply", _points()))
    assert len(o3d.io.read_point_cloud(str(path)).points) == 2048  # what open3d made of it: zeros for the tail
    _refused(capsys, ["grasp", "--cloud", str(path)], "truncated", "2048 vertices", str(path))


def test_cell_grasp_refuses_a_truncated_xyz(tmp_path, capsys):
    path = tmp_path / "object.xyz"
    np.savetxt(path, _points())
    cut = _cut_in_half(path)
    _refused(capsys, ["grasp", "--cloud", str(cut)], "truncated", "no line end")


def test_cell_plan_refuses_a_truncated_npy(tmp_path, capsys):
    path = tmp_path / "object.npy"
    np.save(path, _points())
    _refused(capsys, ["plan", "--cloud", str(_cut_in_half(path))], "truncated")


def test_cell_grasp_refuses_a_garbage_npy_and_a_pickle(tmp_path, capsys):
    garbage = tmp_path / "garbage.npy"
    garbage.write_bytes(os.urandom(4096))
    _refused(capsys, ["grasp", "--cloud", str(garbage)], "not a .npy file")
    pickled = tmp_path / "objects.npy"
    np.save(pickled, np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    _refused(capsys, ["grasp", "--cloud", str(pickled)], "Python objects")


def test_zero_padding_and_nan_are_refused(tmp_path, capsys):
    padded = _points()
    padded[1000:] = 0.0
    np.save(tmp_path / "padded.npy", padded)
    _refused(capsys, ["grasp", "--cloud", str(tmp_path / "padded.npy")], "1048 of 2048 points are exactly (0, 0, 0)")
    with_nan = _points()
    with_nan[7, 1] = np.nan
    np.savetxt(tmp_path / "nan.xyz", with_nan)
    _refused(capsys, ["grasp", "--cloud", str(tmp_path / "nan.xyz")], "NaN")


@pytest.mark.parametrize(
    "name, content, words",
    [("g.ply", os.urandom(3000), "not a PLY file"), ("g.pcd", b"\x00" * 3000, "not a PCD file"),
     ("g.xyz", b"\xff\xfe" + os.urandom(3000), "not a text file"), ("m.xyz", b"1 2 3\n4 5\n", "line 2 has 2 values"),
     ("w.xyz", b"1 2 3\n4 5 x\n", "'x', not a number"), ("e.xyz", b"", "no points"),
     ("n.pts", b"5\n1 2 3\n4 5 6\n", "5 points on its first line"), ("w.npy", b"\x93NUMPY", "damaged"),
     ("s.obj", b"v 1 2 3\n", "supported formats")],
)  # fmt: skip
def test_malformed_files_name_their_fault(tmp_path, name, content, words):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(CloudFileError, match=words.replace("(", r"\(").replace(")", r"\)")):
        read_cloud_file(path)


def test_a_cloud_of_the_wrong_shape_is_refused(tmp_path):
    np.save(tmp_path / "four.npy", np.ones((10, 4)))
    with pytest.raises(CloudFileError, match=r"\(N, 3\).*\(10, 4\)"):
        read_cloud_file(tmp_path / "four.npy")
