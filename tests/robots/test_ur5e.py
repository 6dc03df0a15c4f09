import numpy as np
import pytest

from robots import ur5e
from robots.errors import JointVectorError
from tests.robots.published_dh import UR5E, dh_fk


def test_the_dh_table_is_the_published_one():
    np.testing.assert_array_equal(ur5e.DH.d, UR5E["d"])
    np.testing.assert_array_equal(ur5e.DH.a, UR5E["a"])
    np.testing.assert_array_equal(ur5e.DH.alpha, UR5E["alpha"])


def test_dh_steps_multiply_to_the_published_chain():
    rng = np.random.default_rng(1)
    for q in rng.uniform(ur5e.Q_MIN, ur5e.Q_MAX, size=(20, 6)):
        T = np.eye(4)
        for i in range(6):
            T = T @ ur5e.DH.transform(i, q[i])
        np.testing.assert_allclose(T, dh_fk(q), atol=1e-12)


def test_dh_step_batched_equals_one_angle_at_a_time():
    theta = np.linspace(-3.0, 3.0, 7).reshape(7, 1)
    batch = ur5e.DH.transform(3, theta)
    assert batch.shape == (7, 1, 4, 4)
    for k in range(7):
        np.testing.assert_allclose(batch[k, 0], ur5e.DH.transform(3, float(theta[k, 0])), atol=1e-15)
    np.testing.assert_allclose(ur5e.DH.offset(1), ur5e.DH.transform(1, 0.0))


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((6, 1)), np.array([0, 0, np.nan, 0, 0, 0])])
def test_bad_joint_vector_is_rejected(bad):
    with pytest.raises(JointVectorError, match="joint vector"):
        ur5e.check_joint_vector(bad)
