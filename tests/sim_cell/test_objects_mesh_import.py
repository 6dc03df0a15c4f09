"""User mesh import: formats, scaling, object frame, convex decomposition, errors."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from sim_cell.errors import ObjectError
from sim_cell.objects import load_mesh_object
from sim_cell.objects.mesh_import import mesh_object


def _l_shape() -> trimesh.Trimesh:
    foot = trimesh.creation.box([0.3, 0.1, 0.1])
    post = trimesh.creation.box([0.1, 0.1, 0.3], transform=trimesh.transformations.translation_matrix([0.1, 0.0, 0.1]))
    return trimesh.boolean.union([foot, post], engine="manifold")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply", ".glb"])
def test_box_round_trip_is_scaled_and_recentred(tmp_path: Path, suffix: str) -> None:
    box = trimesh.creation.box([0.2, 0.1, 0.05])
    box.apply_translation([1.0, 2.0, 3.0])
    path = tmp_path / f"box{suffix}"
    box.export(path)
    obj = load_mesh_object(path, target_size=0.6, density=300.0)
    np.testing.assert_allclose(sorted(obj.extents), [0.15, 0.3, 0.6], atol=1e-6)
    lo, hi = obj.mesh.bounds
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-6)
    assert obj.mass == pytest.approx(300.0 * 0.6 * 0.3 * 0.15, rel=1e-5)
    assert obj.name == "mesh_box" and obj.family == "mesh"
    assert len(obj.parts) == 1 and obj.parts[0].kind == "convex"  # a box is convex: no decomposition


def test_concave_mesh_is_decomposed_and_compiles_in_mujoco(tmp_path: Path) -> None:
    path = tmp_path / "ell.obj"
    _l_shape().export(path)
    obj = load_mesh_object(path, target_size=0.8, mass=2.0, max_pieces=8)
    assert 2 <= len(obj.convex_pieces) <= 8
    assert all(piece.is_convex for piece in obj.convex_pieces)
    pieces_volume = sum(piece.volume for piece in obj.convex_pieces)
    assert 0.95 * obj.volume < pieces_volume < 1.3 * obj.volume
    assert obj.mass == pytest.approx(2.0)
    model = mujoco.MjModel.from_xml_string(obj.mjcf_model())
    assert model.ngeom == len(obj.parts) and model.nmesh == len(obj.parts)
    assert model.body_mass[model.body("object").id] == pytest.approx(2.0, rel=1e-6)


def test_convex_pieces_do_not_stand_proud_of_the_surface() -> None:
    # A gripper placed against the real surface must not start inside the physics shape.
    obj = mesh_object(_l_shape(), target_size=0.8, max_pieces=8)
    assert len(obj.convex_pieces) >= 2
    vertices = np.concatenate([piece.vertices for piece in obj.convex_pieces])
    outside = vertices[~obj.mesh.contains(vertices)]
    if len(outside):
        _, distance, _ = trimesh.proximity.closest_point(obj.mesh, outside)
        assert distance.max() < 1e-3


def test_missing_empty_open_and_bad_files_raise(tmp_path: Path) -> None:
    with pytest.raises(ObjectError, match="does not exist"):
        load_mesh_object(tmp_path / "nothing.obj", 0.5)
    (tmp_path / "empty.obj").write_text("")
    with pytest.raises(ObjectError, match="no triangles"):
        load_mesh_object(tmp_path / "empty.obj", 0.5)
    box = trimesh.creation.box([0.3, 0.3, 0.3])
    box.faces = box.faces[:-2]  # one side open
    box.export(tmp_path / "open.stl")
    with pytest.raises(ObjectError, match="open"):
        load_mesh_object(tmp_path / "open.stl", 0.5)
    (tmp_path / "notes.txt").write_text("not a mesh")
    with pytest.raises(ObjectError, match="suffix"):
        load_mesh_object(tmp_path / "notes.txt", 0.5)


def test_degenerate_and_bad_parameters_raise() -> None:
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], faces=[[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], process=False
    )
    assert flat.is_watertight
    with pytest.raises(ObjectError, match="degenerate"):
        mesh_object(flat, 0.5)
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    with pytest.raises(ObjectError, match="target_size"):
        mesh_object(box, 0.0)
    with pytest.raises(ObjectError, match="density"):
        mesh_object(box, 0.5, density=-1.0)


def test_repair_closes_a_small_hole_and_is_off_by_default(tmp_path: Path) -> None:
    box = trimesh.creation.box([0.4, 0.2, 0.2])
    box.faces = box.faces[:-1]  # one triangle missing
    box.export(tmp_path / "holed.stl")
    with pytest.raises(ObjectError, match="open"):
        load_mesh_object(tmp_path / "holed.stl", 0.5)
    obj = load_mesh_object(tmp_path / "holed.stl", 0.5, repair=True)
    assert obj.mesh.is_watertight
    assert obj.volume == pytest.approx(0.5 * 0.25 * 0.25, rel=1e-5)
