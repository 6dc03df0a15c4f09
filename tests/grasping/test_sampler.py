"""Antipodal sampler: friction cone, stroke, grasp-frame geometry, collision freedom, seeding."""

import numpy as np
import pytest
import trimesh

from grasping.errors import GraspingError
from grasping.gripper_collision import ObjectCollisionModel
from grasping.sampler import DEFAULT_CLEARANCE, sample_antipodal, sample_antipodal_grasps
from robots import robotiq_2f140 as gripper

MU = 0.5


@pytest.fixture(scope="module")
def board() -> trimesh.Trimesh:
    # a board 8 cm thick: graspable across its thickness, too big across its length
    return trimesh.creation.box((0.5, 0.3, 0.08))


@pytest.fixture(scope="module")
def sampled(board):
    return sample_antipodal(board, 96, np.random.default_rng(0), friction=MU, rotations=4)


def test_returns_the_requested_number_of_grasps(sampled):
    assert len(sampled) == 96
    assert sampled.contacts.shape == (96, 2, 3) and sampled.normals.shape == (96, 2, 3)


def test_contacts_are_on_the_surface_and_inside_the_friction_cone(board, sampled):
    _, distance, _ = trimesh.proximity.closest_point(board, sampled.contacts.reshape(-1, 3))
    assert distance.max() < 1e-5
    line = sampled.contacts[:, 1] - sampled.contacts[:, 0]
    line /= np.linalg.norm(line, axis=1, keepdims=True)
    cos_limit = np.cos(np.arctan(MU))
    assert np.all(np.einsum("ij,ij->i", line, -sampled.normals[:, 0]) >= cos_limit - 1e-9)
    assert np.all(np.einsum("ij,ij->i", line, sampled.normals[:, 1]) >= cos_limit - 1e-9)


def test_grasp_frame_holds_the_contacts_between_the_pads(sampled):
    grasps = sampled.grasps
    x = grasps.closings
    line = sampled.contacts[:, 1] - sampled.contacts[:, 0]
    assert np.allclose(np.cross(x, line), 0.0, atol=1e-9)  # x along the contact line
    assert np.allclose(np.einsum("ij,ij->i", x, grasps.approaches), 0.0, atol=1e-9)
    midpoint = sampled.contacts.mean(axis=1)
    assert np.allclose(grasps.positions + gripper.GRASP_DEPTH * grasps.approaches, midpoint)
    distance = np.linalg.norm(line, axis=1)
    assert np.allclose(grasps.widths, np.minimum(distance + 2 * DEFAULT_CLEARANCE, gripper.MAX_OPENING))
    assert np.all(grasps.widths <= gripper.MAX_OPENING)


def test_grasps_are_collision_free_and_approach_from_several_directions(board, sampled):
    model = ObjectCollisionModel(board)
    assert not model.gripper_collides(sampled.grasps.poses, sampled.grasps.widths).any()
    # several rotations per contact pair: approach directions differ widely
    assert np.linalg.svd(sampled.grasps.approaches, compute_uv=False)[-1] > 0.1


def test_same_seed_same_grasps_and_other_seed_other_grasps(board):
    a = sample_antipodal_grasps(board, 24, np.random.default_rng(5))
    b = sample_antipodal_grasps(board, 24, np.random.default_rng(5))
    c = sample_antipodal_grasps(board, 24, np.random.default_rng(6))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.widths, b.widths)
    assert not np.allclose(a.poses, c.poses)


def test_object_wider_than_the_stroke_has_no_grasps():
    block = trimesh.creation.box((0.4, 0.4, 0.4))
    assert len(sample_antipodal_grasps(block, 16, np.random.default_rng(0))) == 0


def test_bad_arguments_raise(board):
    with pytest.raises(GraspingError):
        sample_antipodal(board, 10, np.random.default_rng(0), friction=-1.0)
    with pytest.raises(GraspingError):
        sample_antipodal(board, 10, np.random.default_rng(0), rotations=0)
