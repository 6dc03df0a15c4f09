"""User mesh import: formats, units, scaling, object frame, mass, physics parts, errors."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from sim_cell.errors import ObjectError
from sim_cell.objects import MAX_MASS, load_mesh_object
from sim_cell.objects.mesh_import import mesh_object
from sim_cell.objects.user_meshes import UNIT_PER_METRE


def _l_shape() -> trimesh.Trimesh:
    foot = trimesh.creation.box([0.3, 0.1, 0.1])
    post = trimesh.creation.box([0.1, 0.1, 0.3], transform=trimesh.transformations.translation_matrix([0.1, 0.0, 0.1]))
    return trimesh.boolean.union([foot, post], engine="manifold")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb", ".off"])
def test_box_round_trip_is_scaled_and_recentred(tmp_path: Path, suffix: str) -> None:
    box = trimesh.creation.box([0.2, 0.1, 0.05])
    box.apply_translation([1.0, 2.0, 3.0])
    path = tmp_path / f"box{suffix}"
    box.export(path)
    obj = load_mesh_object(path, target_size=0.6, density=300.0, max_mass=None)
    np.testing.assert_allclose(sorted(obj.extents), [0.15, 0.3, 0.6], atol=1e-6)
    lo, hi = obj.mesh.bounds
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-6)
    assert obj.mass == pytest.approx(300.0 * 0.6 * 0.3 * 0.15, rel=1e-5)
    assert obj.name == "mesh_box" and obj.family == "mesh" and obj.mesh.is_watertight
    assert len(obj.parts) == 1 and obj.parts[0].kind == "convex"  # a box is convex: its hull


def test_mass_is_capped_like_the_procedural_objects() -> None:
    box = trimesh.creation.box([0.6, 0.3, 0.15])
    assert mesh_object(box, 0.6, density=300.0).mass == pytest.approx(MAX_MASS)
    assert mesh_object(box, 0.6, mass=2.0).mass == pytest.approx(2.0)


@pytest.mark.parametrize("unit", ["mm", "cm", "inch"])
def test_the_unit_of_the_file_changes_nothing(tmp_path: Path, unit: str) -> None:
    # An open mesh: its repair (a closed hole) must not depend on the unit either.
    shape = _l_shape().subdivide_to_size(0.02)
    shape.update_faces(np.arange(len(shape.faces)) != 0)  # a hole of one small triangle
    for name, scale in (("metres", 1.0), (unit, UNIT_PER_METRE[unit])):
        shape.copy().apply_scale(scale).export(tmp_path / f"{name}.obj")
    in_metres = load_mesh_object(tmp_path / "metres.obj", 0.8)
    in_unit = load_mesh_object(tmp_path / f"{unit}.obj", 0.8)
    assert in_unit.repairs == in_metres.repairs and any("closed 1 hole" in r for r in in_unit.repairs)
    assert in_unit.volume == pytest.approx(in_metres.volume, rel=1e-6)
    np.testing.assert_allclose(in_unit.extents, in_metres.extents, atol=1e-6)


def test_a_concave_piece_is_cut_into_convex_pieces_that_compile_in_mujoco() -> None:
    obj = mesh_object(_l_shape(), target_size=0.8, mass=2.0)
    assert len(obj.parts) >= 2 and all(part.kind == "convex" for part in obj.parts)
    # Cut from the solid itself: together they hold exactly its volume (an L cuts into boxes).
    assert sum(part.to_mesh().volume for part in obj.parts) == pytest.approx(obj.volume, rel=1e-3)
    model = mujoco.MjModel.from_xml_string(obj.mjcf_model())
    assert model.ngeom == len(obj.parts) and model.body_mass[model.body("object").id] == pytest.approx(2.0, rel=1e-6)


def test_a_concave_piece_can_collide_as_a_mesh_sdf() -> None:
    obj = mesh_object(_l_shape(), target_size=0.8, collision="sdf")
    assert [part.kind for part in obj.parts] == ["sdf"]
    model = mujoco.MjModel.from_xml_string(obj.mjcf_model())
    assert model.ngeom == 1 and model.geom_type[0] == mujoco.mjtGeom.mjGEOM_SDF
    piece = obj.parts[0].to_mesh()
    assert piece.is_watertight and piece.volume == pytest.approx(obj.volume, rel=1e-6)


def test_convex_shells_stay_exact_convex_parts() -> None:
    shells = [
        trimesh.creation.box([0.4, 0.1, 0.1]),
        trimesh.creation.icosphere(radius=0.08).apply_translation([0.2, 0, 0]),
    ]
    obj = mesh_object(trimesh.util.concatenate(shells), 0.5)
    assert sorted(part.kind for part in obj.parts) == ["convex", "convex"]
    assert sum(part.to_mesh().volume for part in obj.parts) > obj.volume  # they overlap; the mesh is their union


def test_coacd_decomposition_is_still_available() -> None:
    obj = mesh_object(_l_shape(), target_size=0.8, collision="coacd", max_pieces=8)
    assert 2 <= len(obj.parts) <= 8 and all(part.kind == "convex" for part in obj.parts)
    with pytest.raises(ObjectError, match="collision"):
        mesh_object(_l_shape(), 0.8, collision="voxels")


def test_files_that_cannot_be_repaired_raise(tmp_path: Path) -> None:
    with pytest.raises(ObjectError, match="does not exist"):
        load_mesh_object(tmp_path / "nothing.obj", 0.5)
    (tmp_path / "empty.obj").write_text("")
    with pytest.raises(ObjectError, match="no triangles"):
        load_mesh_object(tmp_path / "empty.obj", 0.5)
    (tmp_path / "nan.off").write_text("OFF\n4 4 0\n0 0 0\n1 0 0\n0 nan 0\n0 0 1\n3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n")
    with pytest.raises(ObjectError, match="NaN"):
        load_mesh_object(tmp_path / "nan.off", 0.5)
    line = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], [[0, 1, 2], [1, 2, 3]], process=False)
    with pytest.raises(ObjectError, match="degenerate"):
        mesh_object(line, 0.5)
    (tmp_path / "notes.txt").write_text("not a mesh")
    with pytest.raises(ObjectError, match="suffix"):
        load_mesh_object(tmp_path / "notes.txt", 0.5)


def test_without_repair_an_open_mesh_is_refused(tmp_path: Path) -> None:
    box = trimesh.creation.box([0.3, 0.3, 0.3])
    box.update_faces(box.face_normals[:, 2] > -0.5)  # no bottom
    box.export(tmp_path / "open.stl")
    with pytest.raises(ObjectError, match="open"):
        load_mesh_object(tmp_path / "open.stl", 0.5, repair=False)
    assert load_mesh_object(tmp_path / "open.stl", 0.5).mesh.is_watertight


def test_bad_parameters_raise() -> None:
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    with pytest.raises(ObjectError, match="target_size"):
        mesh_object(box, 0.0)
    with pytest.raises(ObjectError, match="density"):
        mesh_object(box, 0.5, density=-1.0)
    with pytest.raises(ObjectError, match="mass"):
        mesh_object(box, 0.5, mass=0.0)
