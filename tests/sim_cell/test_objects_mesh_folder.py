"""A folder of user meshes: broken files are skipped with their reason, the others load."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

from sim_cell.dataset_generation import find_meshes
from sim_cell.errors import ObjectError
from sim_cell.objects import load_mesh_folder, readable_mesh_files


def _folder(tmp_path: Path) -> Path:
    trimesh.creation.box([0.3, 0.2, 0.1]).export(tmp_path / "a_box.stl")
    trimesh.creation.cylinder(radius=0.05, height=0.4).export(tmp_path / "c_post.obj")
    (tmp_path / "b_broken.ply").write_bytes(b"ply\nthis is not a mesh\x00\x01")
    (tmp_path / "readme.txt").write_text("not a mesh file: ignored")
    return tmp_path


def test_a_broken_file_is_skipped_and_the_others_load(tmp_path: Path) -> None:
    objects, skipped = load_mesh_folder(_folder(tmp_path), 0.5)
    assert [obj.name for obj in objects] == ["mesh_a_box", "mesh_c_post"]
    assert all(obj.mesh.is_watertight and obj.size == pytest.approx(0.5) for obj in objects)
    assert [s.path.name for s in skipped] == ["b_broken.ply"] and "b_broken.ply" in skipped[0].reason


def test_the_cheap_check_agrees_and_the_dataset_uses_it(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    readable, skipped = readable_mesh_files(folder)
    assert [p.name for p in readable] == ["a_box.stl", "c_post.obj"] and len(skipped) == 1
    assert find_meshes(folder) == readable


def test_a_folder_without_meshes_raises(tmp_path: Path) -> None:
    with pytest.raises(ObjectError, match="no mesh files"):
        load_mesh_folder(tmp_path, 0.5)
    with pytest.raises(ObjectError, match="does not exist"):
        load_mesh_folder(tmp_path / "nowhere", 0.5)
