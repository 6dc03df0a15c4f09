"""Mesh repair: open boxes, several shells, holes, flat sheets, triangle soups; what is reported."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from sim_cell.objects.mesh_holes import boundary_loops, fill_loops
from sim_cell.objects.mesh_repair import SHEET_THICKNESS, repair_mesh


def _box_without(extents: tuple[float, float, float], normal_z: float) -> trimesh.Trimesh:
    """A box with the face whose outward normal has z = `normal_z` removed (subdivided, as CAD writes it)."""
    box = trimesh.creation.box(extents).subdivide_to_size(0.05)
    box.update_faces(np.abs(box.face_normals[:, 2] - normal_z) > 0.5)
    box.remove_unreferenced_vertices()
    box.apply_translation((0, 0, extents[2] / 2))
    return box


def test_an_open_topped_box_becomes_watertight_walls() -> None:
    repaired = repair_mesh(_box_without((0.3, 0.2, 0.15), +1.0))
    mesh = repaired.mesh
    assert mesh.is_watertight and mesh.is_volume
    walls = 0.3 * 0.2 + 2 * (0.3 + 0.2) * 0.15  # area of the five faces
    assert mesh.volume == pytest.approx(walls * SHEET_THICKNESS, rel=0.1)
    assert any("thickened 1 open surface" in r for r in repaired.repairs)
    # The opening stays open: a ray down the middle meets the floor, not a lid.
    hit = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location([[0, 0, 1.0]], [[0, 0, -1.0]])[0]
    assert hit[:, 2].max() < 0.15 * 0.5


def test_a_box_without_its_bottom_is_closed() -> None:
    # The side a scanned object stood on: closed, the box is solid.
    repaired = repair_mesh(_box_without((0.3, 0.2, 0.15), -1.0))
    assert repaired.mesh.is_watertight and repaired.mesh.volume == pytest.approx(0.3 * 0.2 * 0.15, rel=1e-6)
    assert repaired.repairs == ("closed 1 hole (up to 300 mm across)",)


def test_two_overlapping_shells_become_one_solid() -> None:
    a = trimesh.creation.box([0.4, 0.1, 0.1])
    b = trimesh.creation.box([0.1, 0.1, 0.4]).apply_translation([0.15, 0.0, 0.15])
    repaired = repair_mesh(trimesh.util.concatenate([a, b]))  # one mesh, two shells crossing
    mesh = repaired.mesh
    assert mesh.is_watertight and mesh.body_count == 1
    union = 0.4 * 0.1 * 0.1 + 0.1 * 0.1 * 0.4 - 0.1 * 0.1 * 0.1
    assert mesh.volume == pytest.approx(union, rel=1e-6)
    assert len(repaired.pieces) == 2 and any("united 2 shells" in r for r in repaired.repairs)
    assert mesh.contains([[0.15, 0.0, 0.0]])[0]  # inside both shells is inside (ray parity would say no)


def test_shells_touching_at_edges_are_not_welded_into_a_tangle() -> None:
    # A floor and a wall sharing their corner vertices exactly, as box-built CAD files do.
    floor = trimesh.creation.box(bounds=[[0, 0, 0], [0.4, 0.3, 0.02]])
    wall = trimesh.creation.box(bounds=[[0, 0, 0], [0.02, 0.3, 0.3]])
    repaired = repair_mesh(trimesh.util.concatenate([floor, wall]))
    assert repaired.mesh.is_watertight and not any("thickened" in r for r in repaired.repairs)
    assert repaired.mesh.volume == pytest.approx(0.4 * 0.3 * 0.02 + 0.02 * 0.3 * 0.28, rel=1e-6)


def test_small_holes_are_closed_and_reported() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.3)
    sphere.update_faces(np.linalg.norm(sphere.triangles_center - [0, 0, 0.3], axis=1) > 0.04)
    sphere.remove_unreferenced_vertices()
    loops = boundary_loops(sphere)
    assert len(loops) == 1 and fill_loops(sphere, loops).is_watertight
    repaired = repair_mesh(sphere)
    assert repaired.mesh.is_watertight
    assert len(repaired.repairs) == 1 and repaired.repairs[0].startswith("closed 1 hole")


@pytest.mark.filterwarnings("error::RuntimeWarning")  # a flat shell's zero volume must not reach the user
def test_a_flat_sheet_is_thickened_and_keeps_its_window() -> None:
    outer = [[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]
    inner = [[-0.2, -0.1], [0.2, -0.1], [0.2, 0.1], [-0.2, 0.1]]
    vertices = np.column_stack([np.array(outer + inner), np.zeros(8)])
    faces = [f for i in range(4) for f in ([i, (i + 1) % 4, 4 + (i + 1) % 4], [i, 4 + (i + 1) % 4, 4 + i])]
    repaired = repair_mesh(trimesh.Trimesh(vertices, faces))
    mesh = repaired.mesh
    assert mesh.is_watertight
    assert mesh.extents[2] == pytest.approx(SHEET_THICKNESS, abs=1e-3)
    assert mesh.volume == pytest.approx((0.24 - 0.08) * SHEET_THICKNESS, rel=0.15)  # plus rounded rims
    assert not mesh.contains([[0.0, 0.0, 0.0]])[0]  # the window is not filled


def test_a_triangle_soup_is_welded_into_a_solid() -> None:
    box = trimesh.creation.box([0.3, 0.2, 0.1])
    soup = trimesh.Trimesh(box.triangles.reshape(-1, 3), np.arange(36).reshape(-1, 3), process=False)
    repaired = repair_mesh(soup)
    assert repaired.mesh.is_watertight and repaired.mesh.volume == pytest.approx(0.006, rel=1e-6)
    assert repaired.repairs == ()
