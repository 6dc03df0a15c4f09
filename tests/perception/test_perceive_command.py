"""`cell perceive` on a capture folder written by `write_capture`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d

from cell.cli import main
from perception.capture import write_capture


def test_perceive_prints_json_and_writes_ply(tmp_path: Path, box_frames, capsys) -> None:
    write_capture(tmp_path / "capture", box_frames)
    out = tmp_path / "cloud.ply"
    code = main(["perceive", "--frames", str(tmp_path / "capture"), "--out", str(out), "--points", "256", "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["n_points"] == 256 and set(result["points_per_camera"]) == {"kinect_left", "kinect_right"}
    assert np.allclose(result["extent_m"], [0.47, 0.43, 0.34], atol=0.03)
    assert result["correction"]["translation_mm"] < 2.0
    cloud = o3d.io.read_point_cloud(str(out))
    assert len(cloud.points) == 256 and cloud.has_normals()


def test_perceive_text_output(tmp_path: Path, box_frames, capsys) -> None:
    write_capture(tmp_path, box_frames)
    assert main(["perceive", "--frames", str(tmp_path), "--points", "128"]) == 0
    text = capsys.readouterr().out
    assert "points kept" in text and "correction" in text and "table (kinect_left)" in text
    assert "table edges (kinect_right)  fitted" in text


def test_perceive_reports_a_missing_capture(tmp_path: Path, capsys) -> None:
    assert main(["perceive", "--frames", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err
