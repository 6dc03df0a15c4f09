import numpy as np
import pytest

from robots import ur5e
from robots.errors import JointVectorError


def _rot_z(t: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _rot_x(t: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


# UR's published UR5e table, typed in again so the test does not read the module's constants.
D = [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996]
A = [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0]
ALPHA = [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0]


def independent_fk(q: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    for i in range(6):
        T = T @ _rot_z(q[i]) @ _trans(0, 0, D[i]) @ _trans(A[i], 0, 0) @ _rot_x(ALPHA[i])
    return T


def test_fk_equals_independent_dh_on_random_q():
    rng = np.random.default_rng(1)
    for q in rng.uniform(ur5e.Q_MIN, ur5e.Q_MAX, size=(50, 6)):
        np.testing.assert_allclose(ur5e.forward_kinematics(q), independent_fk(q), atol=1e-12)


def test_zero_pose_is_the_published_one():
    # UR5e at q = 0: the arm stretched along the base's -x axis.
    T = ur5e.forward_kinematics(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-9)


def test_batch_equals_single():
    rng = np.random.default_rng(2)
    q = rng.uniform(-np.pi, np.pi, size=(20, 6))
    batch = ur5e.forward_kinematics_batch(q)
    for k in range(len(q)):
        np.testing.assert_allclose(batch[k], ur5e.forward_kinematics(q[k]), atol=1e-12)


def test_link_frames_end_in_tool0():
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.7, 2.0])
    frames = ur5e.link_frames(q)
    assert frames.shape == (6, 4, 4)
    np.testing.assert_allclose(frames[-1], ur5e.forward_kinematics(q))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((6, 1)), np.array([0, 0, np.nan, 0, 0, 0])])
def test_bad_joint_vector_is_rejected(bad):
    with pytest.raises(JointVectorError, match="joint vector"):
        ur5e.forward_kinematics(bad)
