"""Dense labels: the grasps anchored on observed points of a known mesh."""

import numpy as np
import pytest
import trimesh

from grasping.dataset import DenseRecord, ObjectRecord, read_object_file, write_object_file
from grasping.dense_labels import label_points, sample_label_pairs
from grasping.gripper_collision import ObjectCollisionModel
from robots import robotiq_2f140 as gripper

THICKNESS = 0.06  # [m] a board the 2F-140 closes across


@pytest.fixture(scope="module")
def board() -> ObjectCollisionModel:
    return ObjectCollisionModel(trimesh.creation.box((THICKNESS, 0.5, 0.4)))


def _face_points(n: int, rng: np.random.Generator, noise: float = 0.002) -> np.ndarray:
    """Points seen on the board's +x face near its top edge (where a gripper reaches from
    above: the pads hold 40 mm below the palm), with depth noise."""
    yz = rng.uniform([-0.2, 0.165], [0.2, 0.195], (n, 2))
    x = THICKNESS / 2 + rng.normal(0.0, noise, n)
    return np.column_stack([x, yz])


def test_a_face_point_anchors_a_grasp_across_the_board(board):
    labels = label_points(board, _face_points(50, np.random.default_rng(0)))
    assert labels.graspable.all()
    np.testing.assert_allclose(labels.contact[:, 0], THICKNESS / 2, atol=1e-6)  # on the true surface
    np.testing.assert_allclose(labels.partner[:, 0], -THICKNESS / 2, atol=1e-6)
    np.testing.assert_allclose(labels.width, THICKNESS + 0.01, atol=1e-6)  # + 5 mm clearance a side
    poses = labels.grasp_poses()[labels.valid]  # (n, 4, 4) every valid rotation
    np.testing.assert_allclose(poses[:, :3, 0], np.tile([-1.0, 0.0, 0.0], (len(poses), 1)), atol=1e-6)  # x: to c2
    assert not board.gripper_collides(poses, np.repeat(labels.width, labels.rotations)[labels.valid.ravel()]).any()


def test_rotations_that_put_the_palm_into_the_object_are_invalid(board):
    labels = label_points(board, np.array([[THICKNESS / 2, 0.0, 0.0]]))  # the middle of a big face
    assert not labels.valid.any()  # every approach drives the palm into the 0.5 x 0.4 face
    edge = label_points(board, np.array([[THICKNESS / 2, 0.0, 0.195]]))  # 5 mm below the top edge
    approaches = edge.grasp_poses()[0, edge.valid[0], :3, 2]
    assert len(approaches) and np.all(approaches[:, 2] < -0.5)  # only from above, onto the edge


def test_points_off_the_surface_and_too_thick_parts_get_no_grasp(board):
    far = label_points(board, np.array([[THICKNESS / 2 + 0.05, 0.0, 0.19]]))
    assert not far.graspable.any()
    block = ObjectCollisionModel(trimesh.creation.box((0.3, 0.3, 0.3)))  # wider than the stroke
    assert not label_points(block, np.array([[0.15, 0.0, 0.14]])).graspable.any()
    assert gripper.MAX_OPENING < 0.3


def test_pairs_are_far_apart_unique_and_scored(board):
    rng = np.random.default_rng(1)
    labels = label_points(board, _face_points(200, rng))
    pairs = sample_label_pairs(labels, np.zeros(3), np.array([0.0, 0.0, -1.0]), 0.35, 8, rng)
    assert len(pairs.i) > 100
    centres = 0.5 * (labels.contact + labels.partner)
    assert np.all(np.linalg.norm(centres[pairs.i] - centres[pairs.j], axis=1) >= 0.15)
    assert len({(int(a), int(b)) for a, b in zip(pairs.i, pairs.j)}) == len(pairs.i)
    assert np.all(pairs.i < pairs.j)
    assert np.all((pairs.quality >= 0) & (pairs.quality <= 1)) and pairs.quality.max() > 0


def test_dense_labels_round_trip_through_the_object_file(board, tmp_path):
    rng = np.random.default_rng(2)
    labels = label_points(board, _face_points(30, rng))
    pairs = sample_label_pairs(labels, np.zeros(3), np.array([0.0, 0.0, -1.0]), 0.35, 4, rng)
    record = ObjectRecord(
        "board.procedural",
        1.0,
        np.tile(np.eye(4), (1, 2, 1, 1)),
        np.zeros(1),
        np.zeros(1),
        np.zeros(1),
        dense=DenseRecord(np.arange(30), labels, pairs),
    )
    back = read_object_file(write_object_file(tmp_path / "o.h5", record)).dense
    np.testing.assert_array_equal(back.labels.valid, labels.valid)
    np.testing.assert_allclose(back.labels.contact, labels.contact, atol=1e-6)
    np.testing.assert_array_equal(back.pairs.j, pairs.j)
    np.testing.assert_allclose(back.pairs.quality, pairs.quality, atol=1e-6)
