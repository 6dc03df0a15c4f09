"""Rigid transforms: inverse, yaw rotations and rotation vectors on stacks and single poses."""

import numpy as np
import pytest

from spatial import inverse, pose, rotation_vector, yaw_rotation


def _rodrigues(w: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(w)
    if angle == 0.0:
        return np.eye(3)
    k = w / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def _random_poses(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, np.pi, n)
    return pose(np.stack([_rodrigues(a * w) for a, w in zip(angles, axes, strict=True)]), rng.uniform(-1, 1, (n, 3)))


def test_pose_places_rotation_and_translation():
    R = yaw_rotation(0.3)
    T = pose(R, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T[:3, :3], R)
    np.testing.assert_array_equal(T[:3, 3], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(pose(), np.eye(4))
    assert pose(translation=np.zeros((5, 3))).shape == (5, 4, 4)  # the rotation broadcasts


def test_inverse_undoes_the_pose_batched_and_single():
    T = _random_poses(20, seed=0)
    T_inv = inverse(T)
    np.testing.assert_allclose(T_inv @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-14)
    np.testing.assert_allclose(T_inv, np.linalg.inv(T), atol=1e-12)
    for k in range(len(T)):
        np.testing.assert_allclose(inverse(T[k]), T_inv[k], atol=0)


def test_yaw_rotation_turns_x_toward_y_and_adds_up():
    np.testing.assert_allclose(yaw_rotation(np.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(yaw_rotation(0.4) @ yaw_rotation(-1.1), yaw_rotation(-0.7), atol=1e-15)
    angles = np.linspace(-3.0, 3.0, 6).reshape(2, 3)
    batch = yaw_rotation(angles)
    assert batch.shape == (2, 3, 3, 3)
    np.testing.assert_allclose(batch[1, 2], yaw_rotation(angles[1, 2]), atol=0)
    np.testing.assert_allclose(rotation_vector(batch[1, 2]), [0.0, 0.0, 3.0], atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-4, 0.5, 2.0, np.pi - 1e-4, np.pi - 1e-9, np.pi])
def test_rotation_vector_inverts_rodrigues(angle):
    rng = np.random.default_rng(1)
    for _ in range(10):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        w = rotation_vector(_rodrigues(angle * axis))
        assert np.linalg.norm(w) == pytest.approx(angle, abs=1e-9)
        np.testing.assert_allclose(_rodrigues(w), _rodrigues(angle * axis), atol=1e-9)


def test_rotation_vector_batched_equals_single():
    R = _random_poses(30, seed=2)[:, :3, :3]
    batch = rotation_vector(R)
    for k in range(len(R)):
        np.testing.assert_allclose(rotation_vector(R[k]), batch[k], atol=0)
