"""The cloud-only antipodal sampler on synthetic clouds of a box standing on the table."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasping.cloud_sampler import (
    FingerClearance,
    estimate_com,
    estimate_normals,
    points_in_gripper,
    sample_cloud_antipodal,
)
from grasping.errors import GraspingError
from grasping.gripper_collision import lowest_box_z
from robots import robotiq_2f140 as gripper

SIZE = (0.3, 0.06, 0.2)  # a slab standing on the table: graspable across its 6 cm


def slab_cloud(n: int = 3000, seed: int = 0, noise: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 3) on every face of the slab but its bottom (the table hides it), and outward normals."""
    box = trimesh.creation.box(SIZE)
    box.apply_translation([0.0, 0.0, SIZE[2] / 2])
    points, faces = trimesh.sample.sample_surface_even(box, 4 * n, seed=seed)
    normals = box.face_normals[faces]
    seen = normals[:, 2] > -0.5
    rng = np.random.default_rng(seed)
    pick = rng.choice(np.flatnonzero(seen), n, replace=False)
    return points[pick] + noise * rng.standard_normal((n, 3)), normals[pick]


def test_pca_normals_face_the_camera_that_saw_each_point() -> None:
    points, truth = slab_cloud()
    cameras = points + 0.8 * truth + np.array([0.0, 0.0, 0.3])  # each point's camera, on its outer side
    normals = estimate_normals(points, cameras)
    agree = np.einsum("ij,ij->i", normals, truth)
    assert np.mean(agree > 0.9) > 0.9  # edges blur a few
    assert np.mean(agree < 0) < 0.02  # and hardly any points the wrong way
    with pytest.raises(GraspingError, match="one camera position per point"):
        estimate_normals(points, cameras[:2])


def test_cloud_grasps_pinch_the_slab_across_its_thickness_free_of_cloud_and_table() -> None:
    points, normals = slab_cloud(noise=0.001)
    found = sample_cloud_antipodal(points, 64, np.random.default_rng(0), normals=normals, table_z=0.0)
    assert len(found) == 64
    poses, widths = found.grasps.poses, found.grasps.widths
    closing = poses[:, :3, 0]
    assert np.all(np.abs(closing[:, 1]) > np.cos(np.arctan(0.5)))  # across the 6 cm (y), inside the cone
    assert np.all(widths <= gripper.MAX_OPENING) and np.all(widths > SIZE[1])
    assert not points_in_gripper(points, poses, widths).any()
    assert np.all(lowest_box_z(poses, widths) >= 0.005)
    contact_gap = np.linalg.norm(found.contacts[:, 1] - found.contacts[:, 0], axis=1)
    assert np.allclose(contact_gap, SIZE[1], atol=0.01)
    # the contacts are cloud points, the normals the cloud's
    assert np.isin(found.contacts.reshape(-1, 3).view([("", float)] * 3), points.view([("", float)] * 3)).all()


def test_the_table_takes_away_grasps_that_reach_below_its_top() -> None:
    points, normals = slab_cloud()
    points = points - [0.0, 0.0, 0.15]  # the slab sunk 15 cm: only its top stands out
    kept = sample_cloud_antipodal(points, 64, np.random.default_rng(0), normals=normals, table_z=0.0)
    free = sample_cloud_antipodal(points, 64, np.random.default_rng(0), normals=normals, table_z=None)
    assert np.all(lowest_box_z(kept.grasps.poses, kept.grasps.widths) >= 0.005)
    assert np.any(lowest_box_z(free.grasps.poses, free.grasps.widths) < 0.0)


def test_a_point_between_the_fingers_is_fine_one_in_a_finger_is_not() -> None:
    T = np.eye(4)
    width = 0.08
    centre = np.array([0.0, 0.0, gripper.GRASP_DEPTH])
    in_finger = centre + [width / 2 + gripper.FINGER_THICKNESS / 2, 0.0, 0.0]
    assert not points_in_gripper(centre[None], T[None], np.array([width]))[0]
    assert points_in_gripper(in_finger[None], T[None], np.array([width]))[0]


def test_finger_clearance_looks_behind_and_beside_the_fingers_never_between_them() -> None:
    T = np.eye(4)
    width = 0.08
    back = width / 2 + gripper.FINGER_THICKNESS  # the right finger's back face, on +x
    z = gripper.GRASP_DEPTH
    behind = np.array([back + 0.015, 0.0, z])
    beside = np.array([back - 0.006, gripper.PAD_WIDTH / 2 + 0.004, z])
    between = np.array([width / 2 - 0.004, 0.0, z])  # 4 mm inside the pad: the contact side
    clearance = FingerClearance(outward=0.02, sideways=0.005)
    for point, needs_clearance in ((behind, True), (beside, True), (between, False)):
        for mirrored in (point, point * [-1.0, 1.0, 1.0]):  # the left finger as the right
            found = points_in_gripper(mirrored[None], T[None], np.array([width]), margin=0.0,
                                      finger_clearance=clearance)[0]  # fmt: skip
            assert found == needs_clearance, mirrored
            assert not points_in_gripper(mirrored[None], T[None], np.array([width]), margin=0.0)[0]
    # the point 15 mm behind the finger is clear of a 1 cm clearance
    assert not points_in_gripper(behind[None], T[None], np.array([width]), margin=0.0,
                                 finger_clearance=FingerClearance(outward=0.01))[0]  # fmt: skip


def test_same_seed_same_grasps() -> None:
    points, normals = slab_cloud()
    a = sample_cloud_antipodal(points, 32, np.random.default_rng(5), normals=normals)
    b = sample_cloud_antipodal(points, 32, np.random.default_rng(5), normals=normals)
    assert np.array_equal(a.grasps.poses, b.grasps.poses)


def test_a_flat_cloud_gives_no_grasp_and_the_com_is_the_centroid() -> None:
    rng = np.random.default_rng(0)
    sheet = np.column_stack([rng.uniform(-0.3, 0.3, (500, 2)), np.full(500, 0.1)])
    up = np.tile([0.0, 0.0, 1.0], (500, 1))
    assert len(sample_cloud_antipodal(sheet, 16, rng, normals=up)) == 0  # nothing to pinch
    assert np.allclose(estimate_com(sheet), sheet.mean(axis=0))
