"""Training variants of the user-like meshes: seeded, every kind, unlike the evaluation shapes, importable."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from sim_cell.objects import load_mesh_object
from sim_cell.objects.training_meshes import VARIANTS, main, write_training_meshes
from sim_cell.objects.user_meshes import UNIT_PER_METRE, USER_MESHES


def _extents(path: Path, unit: str) -> np.ndarray:
    return trimesh.load(path, force="mesh").extents / UNIT_PER_METRE[unit]


def test_variants_cycle_the_kinds_and_depend_only_on_seed_and_index(tmp_path: Path) -> None:
    kinds = len(USER_MESHES)
    many = write_training_meshes(tmp_path / "many", kinds + 2, seed=5)
    few = write_training_meshes(tmp_path / "few", 3, seed=5)
    other = write_training_meshes(tmp_path / "other", 3, seed=6)
    assert [p.name.split("_", 1)[1] for p in many[:kinds]] == [f"{e.name}.{e.fmt}" for e in USER_MESHES]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(many, few))  # not on how many are written
    assert all(a.read_bytes() != b.read_bytes() for a, b in zip(few, other))
    first, again = many[0], many[kinds]  # the same kind, another variant
    assert not np.allclose(_extents(first, USER_MESHES[0].unit), _extents(again, USER_MESHES[0].unit))


@pytest.mark.parametrize("entry", USER_MESHES, ids=lambda e: e.name)
def test_each_kind_has_a_variant_unlike_its_evaluation_shape(entry) -> None:
    shells = VARIANTS[entry.name](np.random.default_rng([0, 0]))
    variant = trimesh.util.concatenate(shells).extents
    evaluation = trimesh.util.concatenate(entry.build()).extents
    assert variant.shape == (3,) and np.all(np.isfinite(variant))
    assert np.abs(variant / variant.max() - evaluation / evaluation.max()).max() > 0.01  # other proportions


@pytest.mark.parametrize("index", range(len(USER_MESHES)), ids=[e.name for e in USER_MESHES])
def test_every_kind_of_variant_imports_as_a_watertight_solid(tmp_path: Path, index: int) -> None:
    path = write_training_meshes(tmp_path, index + 1, seed=1)[index]
    obj = load_mesh_object(path, 0.4)  # small: a cheap thickening grid
    assert obj.mesh.is_watertight and obj.mesh.is_volume and obj.volume > 0
    assert obj.size == pytest.approx(0.4) and 0 < obj.mass <= 4.0


def test_the_command_writes_the_files_and_refuses_no_meshes(tmp_path: Path, capsys) -> None:
    assert main(["--out", str(tmp_path), "--count", "2", "--seed", "3"]) == 0
    assert len(list(tmp_path.iterdir())) == 2 and "2 training meshes" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path), "--count", "0"])
    assert "at least one mesh" in capsys.readouterr().err
