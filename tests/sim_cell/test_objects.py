"""Procedural object families: geometry, mass properties, MJCF, determinism, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from sim_cell.errors import ObjectError
from sim_cell.objects import FAMILIES, MAX_MASS, SIZE_LIMITS, make_object
from sim_cell.objects.sim_object import mass_properties

REQUIRED = (
    "chair",
    "stool",
    "open_bin",
    "shelf",
    "toy_box",
    "picture_frame",
    "step_stair",
    "table",
    "long_board",
    "barrel",
)
SEEDS = (0, 1, 2)


def test_required_families_exist() -> None:
    assert set(REQUIRED) <= set(FAMILIES)
    assert len(FAMILIES) >= 14


@pytest.mark.parametrize("family", FAMILIES)
def test_family_builds_watertight_solids_of_the_right_size(family: str) -> None:
    for seed in SEEDS:
        obj = make_object(family, seed)
        assert obj.name == f"{family}_{seed:04d}" and obj.family == family
        mesh = obj.mesh
        assert mesh.is_watertight and mesh.is_volume and mesh.body_count == 1
        assert SIZE_LIMITS[0] <= obj.size <= SIZE_LIMITS[1]
        assert obj.volume > 0
        lo, hi = mesh.bounds  # object frame: bounding-box bottom centre at the origin
        np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-6)
        # mass from density and the union's real volume; within what two arms can lift
        assert obj.mass == pytest.approx(obj.density * obj.volume, rel=1e-9)
        assert 0.3 < obj.mass <= MAX_MASS + 1e-9
        assert np.all(obj.com > lo) and np.all(obj.com < hi)
        np.testing.assert_allclose(obj.inertia, obj.inertia.T)
        assert np.all(np.linalg.eigvalsh(obj.inertia) > 0)
        # every part is thick enough to be a real board, and some feature fits the 140 mm stroke
        thickness = [p.size.min() if p.kind == "box" else 2 * p.size[0] for p in obj.parts]
        assert min(thickness) >= 0.012
        assert min(thickness) <= 0.12
        assert len(obj.convex_pieces) == len(obj.parts)


def test_union_volume_is_less_than_the_sum_of_overlapping_parts() -> None:
    obj = make_object("chair", 5)
    parts_volume = sum(piece.volume for piece in obj.convex_pieces)
    assert obj.volume < parts_volume  # overlaps counted once
    assert obj.volume > 0.9 * parts_volume


def test_same_seed_gives_the_identical_object_and_seeds_differ() -> None:
    for family in ("chair", "barrel", "crate"):
        a, b, c = make_object(family, 7), make_object(family, 7), make_object(family, 8)
        np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
        np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
        assert a.mass == b.mass
        assert not np.allclose(a.extents, c.extents)


def test_explicit_size_sets_the_largest_extent() -> None:
    for family in ("chair", "table", "long_board", "open_bin"):
        assert make_object(family, 3, size=0.8).size == pytest.approx(0.8, abs=0.02)


@pytest.mark.parametrize("family", FAMILIES)
def test_mujoco_mass_properties_and_geoms_match(family: str) -> None:
    obj = make_object(family, 0)
    T_world_object = np.eye(4)
    T_world_object[:3, 3] = (0.1, -0.2, 0.3)
    model = mujoco.MjModel.from_xml_string(obj.mjcf_model(T_world_object))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.body("object").id
    assert model.ngeom == len(obj.parts)
    assert model.body_mass[body] == pytest.approx(obj.mass, rel=1e-6)
    np.testing.assert_allclose(model.body_ipos[body], obj.com, atol=1e-6)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[body])
    R = R.reshape(3, 3)
    np.testing.assert_allclose(
        R @ np.diag(model.body_inertia[body]) @ R.T, obj.inertia, atol=1e-6 * np.abs(obj.inertia).max()
    )
    # the geoms cover the same box in the world as the mesh
    corners = []
    for g in range(model.ngeom):
        size = model.geom_size[g]
        half = size if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else np.array([size[0], size[0], size[1]])
        local = np.array(np.meshgrid(*[(-h, h) for h in half])).reshape(3, -1).T
        corners.append(local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g])
    corners = np.vstack(corners)
    world = obj.mesh_in_world(T_world_object)
    # cylinder boxes over-cover a round part slightly; boxes match exactly
    assert np.all(corners.min(axis=0) <= world.bounds[0] + 1e-6)
    np.testing.assert_allclose(corners.max(axis=0), world.bounds[1], atol=0.02)


@pytest.mark.parametrize("family", ("chair", "stool", "shelf", "barrel", "suitcase", "step_stair", "picture_frame"))
def test_object_stands_still_when_dropped_in_mujoco(family: str) -> None:
    obj = make_object(family, 1)
    T = np.eye(4)
    T[2, 3] = 0.002
    xml = (
        '<mujoco><option timestep="0.002"/><worldbody><geom name="floor" type="plane" size="2 2 0.1"/>'
        f"{obj.mjcf_body('object', T)}</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    quat = data.qpos[3:7]
    tilt = 2 * np.degrees(np.arccos(min(1.0, abs(quat[0]))))
    assert tilt < 2.0
    assert abs(data.qpos[2]) < 0.01
    assert np.linalg.norm(data.qvel) < 0.05


def test_bad_family_seed_or_size_raise_object_error() -> None:
    with pytest.raises(ObjectError, match="Available families"):
        make_object("sofa", 0)
    with pytest.raises(ObjectError, match="seed"):
        make_object("chair", -1)
    with pytest.raises(ObjectError, match="size"):
        make_object("chair", 0, size=2.0)


def _inside_parts(obj, points: np.ndarray, tol: float) -> np.ndarray:
    """(N,) bool: which points lie within `tol` [m] of the inside of some exact primitive."""
    inside = np.zeros(len(points), bool)
    for part in obj.parts:
        T_part_object = np.linalg.inv(part.T_object_part)
        local = points @ T_part_object[:3, :3].T + T_part_object[:3, 3]
        if part.kind == "box":
            inside |= np.all(np.abs(local) <= part.size / 2 + tol, axis=1)
        else:
            radius, length = part.size
            inside |= (np.linalg.norm(local[:, :2], axis=1) <= radius + tol) & (np.abs(local[:, 2]) <= length / 2 + tol)
    return inside


@pytest.mark.parametrize("family", FAMILIES)
def test_mesh_surface_is_the_surface_of_the_exact_primitives(family: str) -> None:
    obj = make_object(family, 0)
    points, faces = obj.mesh.sample(3000, return_index=True, seed=0)
    normals = obj.mesh.face_normals[faces]
    assert np.all(_inside_parts(obj, points, 1e-4))  # every surface point is on a part (MuJoCo geom)
    outside = ~_inside_parts(obj, points + 0.002 * normals, 0.0)
    assert outside.mean() > 0.99  # and just outside it no part is left over


@pytest.mark.parametrize("family", ("toy_box", "cabinet", "suitcase"))
def test_closed_boxes_have_the_mass_properties_of_their_walls(family: str) -> None:
    obj = make_object(family, 0)
    assert obj.density < 300.0  # hollow: far lighter than solid wood or plastic

    _, _, solid_inertia = mass_properties(obj.mesh, obj.density)  # the same mass, spread evenly
    # walls carry the mass far from the centre: a larger moment about every principal axis
    assert np.trace(obj.inertia) > 1.15 * np.trace(solid_inertia)
