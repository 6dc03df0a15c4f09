"""Gripper-object (FCL + occupancy) and gripper-gripper (vectorised SAT vs FCL) collision."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from grasping.errors import MeshError
from grasping.gripper_collision import (
    ObjectCollisionModel,
    gripper_boxes,
    grippers_collide,
    grippers_collide_fcl,
)
from robots import robotiq_2f140 as gripper


def _pose(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


@pytest.fixture(scope="module")
def slab() -> ObjectCollisionModel:
    return ObjectCollisionModel(trimesh.creation.box((0.6, 0.4, 0.3)))


def test_box_table_matches_the_gripper_model():
    widths = np.array([0.0, 0.0123, 0.0755, 0.1, 0.1004, 0.1399, gripper.MAX_OPENING])
    centres, halves = gripper_boxes(widths)
    for w, c, h in zip(widths, centres, halves):
        boxes = gripper.collision_boxes(float(w))
        assert np.allclose(c, [b.T_grasp_box[:3, 3] for b in boxes], atol=1e-12)
        assert np.allclose(h, [b.half_extents for b in boxes], atol=1e-12)


def test_gripper_inside_the_object_collides_and_beside_it_does_not(slab):
    down = Rotation.from_euler("x", np.pi).as_matrix()  # approach along -z
    inside = _pose(np.eye(3), (0.0, 0.0, -0.05))  # wholly inside: no triangle is touched
    beside = _pose(down, (0.6, 0.0, 0.1))  # 0.3 m clear of the +x face
    straddling = _pose(down, (0.0, 0.0, 0.15 + gripper.GRASP_DEPTH))  # pads around the top face
    hits = slab.gripper_collides(np.stack([inside, beside, straddling]), np.array([0.08, 0.08, 0.08]))
    assert hits.tolist() == [True, False, True]


def test_gripper_straddling_a_thin_wall_only_when_open_wide_enough():
    wall = ObjectCollisionModel(trimesh.creation.box((0.04, 0.5, 0.5)))
    down = Rotation.from_euler("x", np.pi).as_matrix()
    T = _pose(down, (0.0, 0.0, 0.25 + gripper.GRASP_DEPTH - 0.01))  # fingers reach 1 cm past the top
    hits = wall.gripper_collides(np.stack([T, T]), np.array([0.06, 0.03]))
    assert hits.tolist() == [False, True]


def test_open_mesh_is_refused():
    mesh = trimesh.creation.box((0.2, 0.2, 0.2))
    mesh.update_faces(np.arange(len(mesh.faces) - 1))
    with pytest.raises(MeshError):
        ObjectCollisionModel(mesh)


def test_vectorised_gripper_pairs_agree_with_fcl():
    rng = np.random.default_rng(3)
    n = 150
    A = np.stack([_pose(R, rng.uniform(-0.12, 0.12, 3)) for R in Rotation.random(n, random_state=4).as_matrix()])
    B = np.stack([_pose(R, rng.uniform(-0.12, 0.12, 3)) for R in Rotation.random(n, random_state=5).as_matrix()])
    wa, wb = rng.uniform(0.0, 0.14, n), rng.uniform(0.0, 0.14, n)
    fast = grippers_collide(A, wa, B, wb)
    exact = np.array([grippers_collide_fcl(A[i], wa[i], B[i], wb[i]) for i in range(n)])
    assert 0 < exact.sum() < n  # the sample has both outcomes
    assert np.array_equal(fast, exact)


def test_far_apart_grippers_do_not_collide_and_coincident_ones_do():
    T = np.eye(4)
    far = _pose(np.eye(3), (1.0, 0.0, 0.0))
    hits = grippers_collide(np.stack([T, T]), np.array([0.1, 0.1]), np.stack([far, T]), np.array([0.1, 0.0]))
    assert hits.tolist() == [False, True]
