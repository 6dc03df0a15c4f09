"""The user-like mesh set: every format and unit is written, every mesh imports watertight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from sim_cell.objects import load_mesh_object, readable_mesh_files
from sim_cell.objects.user_meshes import UNIT_PER_METRE, USER_MESHES, write_user_meshes


def test_the_set_covers_every_format_and_unit_and_the_broken_files_are_skipped(tmp_path: Path) -> None:
    paths = write_user_meshes(tmp_path)
    assert {p.suffix for p in paths} >= {".obj", ".stl", ".ply", ".glb", ".off"}
    assert {entry.unit for entry in USER_MESHES} == set(UNIT_PER_METRE)
    readable, skipped = readable_mesh_files(tmp_path)
    assert sorted(p.stem for p in readable) == sorted(entry.name for entry in USER_MESHES)
    assert len(skipped) == 4 and all(s.path.stem.startswith("broken_") for s in skipped)
    for entry in USER_MESHES:  # sized like the project's large objects, in the file's unit
        extent = trimesh.load(tmp_path / f"{entry.name}.{entry.fmt}", force="mesh").extents.max()
        assert 0.4 <= extent / UNIT_PER_METRE[entry.unit] <= 1.0, entry.name


@pytest.mark.parametrize("entry", USER_MESHES, ids=lambda e: e.name)
def test_every_user_mesh_imports_as_a_watertight_solid(tmp_path: Path, entry) -> None:
    shells = entry.build()
    path = tmp_path / f"{entry.name}.{entry.fmt}"
    write_user_meshes(tmp_path, broken=False)
    obj = load_mesh_object(path, 0.4)  # small: a cheap thickening grid
    assert obj.mesh.is_watertight and obj.mesh.is_volume and obj.volume > 0
    assert obj.size == pytest.approx(0.4)
    if len(shells) > 1:
        assert any("united" in r for r in obj.repairs)
    if not all(shell.is_watertight for shell in shells):
        assert any(r.startswith(("closed", "thickened")) for r in obj.repairs)
    assert np.isfinite(obj.mass) and 0 < obj.mass <= 4.0
