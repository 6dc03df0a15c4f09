"""The UR5e's Pinocchio model: published DH forward kinematics, batched equals
unbatched, Jacobians against finite differences, closed-loop IK."""

import numpy as np
import pinocchio as pin
import pytest

from robots import ur5e
from robots.arm_kinematics import ArmKinematics, ur5e_kinematics
from robots.errors import JointVectorError, RobotsError
from spatial import rotation_vector
from tests.robots.published_dh import dh_fk


@pytest.fixture(scope="module")
def kinematics() -> ArmKinematics:
    return ur5e_kinematics()


def test_tool_pose_is_the_published_dh_chain(kinematics):
    rng = np.random.default_rng(1)
    for q in rng.uniform(ur5e.Q_MIN, ur5e.Q_MAX, size=(50, 6)):
        np.testing.assert_allclose(kinematics.tool_pose(q), dh_fk(q), atol=1e-12)


def test_zero_pose_is_the_published_one(kinematics):
    # UR5e at q = 0: the arm stretched along the base's -x axis.
    np.testing.assert_allclose(kinematics.tool_pose(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-9)


def test_link_i_is_dh_frame_i_minus_1_turned_by_q_i(kinematics):
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.7, 2.0])
    chain = kinematics.chain_poses(q)
    assert chain.shape == (7, 4, 4)
    T_dh = np.eye(4)
    for i in range(6):
        turned = T_dh @ ur5e.DH.transform(i, q[i]) @ np.linalg.inv(ur5e.DH.offset(i))
        np.testing.assert_allclose(chain[i], turned, atol=1e-12)
        T_dh = T_dh @ ur5e.DH.transform(i, q[i])
    np.testing.assert_allclose(chain[6], kinematics.tool_pose(q), atol=1e-15)


@pytest.mark.parametrize("batch_shape", [(1,), (30,), (8, 2)])
def test_batched_equals_unbatched(kinematics, batch_shape):
    q = np.random.default_rng(2).uniform(-2 * np.pi, 2 * np.pi, batch_shape + (6,))
    batch = kinematics.chain_poses_batch(q)
    assert batch.shape == batch_shape + (7, 4, 4)
    for index in np.ndindex(*batch_shape):
        np.testing.assert_allclose(batch[index], kinematics.chain_poses(q[index]), atol=1e-12)
    np.testing.assert_allclose(kinematics.tool_poses_batch(q), batch[..., -1, :, :])


def test_jacobian_matches_finite_differences(kinematics):
    eps = 1e-7
    for q in np.random.default_rng(3).uniform(-np.pi, np.pi, (5, 6)):
        J, T = kinematics.jacobian(q)
        np.testing.assert_allclose(T, kinematics.tool_pose(q), atol=1e-15)
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = eps
            T_moved = kinematics.tool_pose(q + dq)
            twist = np.concatenate([T_moved[:3, 3] - T[:3, 3], rotation_vector(T_moved[:3, :3] @ T[:3, :3].T)]) / eps
            np.testing.assert_allclose(twist, J[:, j], atol=1e-6)


def test_clik_reaches_poses_from_nearby_seeds(kinematics):
    rng = np.random.default_rng(4)
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        T = kinematics.tool_pose(q)
        result = kinematics.clik(T, q + rng.uniform(-0.2, 0.2, 6))
        assert result.error < 1e-12 and result.iterations < 50
        np.testing.assert_allclose(kinematics.tool_pose(result.q), T, atol=1e-11)


def test_clik_stops_at_the_iteration_budget(kinematics):
    T = np.eye(4)
    T[:3, 3] = [2.0, 0.0, 0.5]  # out of reach
    result = kinematics.clik(T, np.zeros(6), iterations=5)
    assert result.iterations == 5 and result.error > 0.5


@pytest.mark.parametrize("bad", [np.zeros(5), np.zeros((6, 1)), np.array([0, 0, np.nan, 0, 0, 0])])
def test_bad_joint_vectors_are_rejected(kinematics, bad):
    with pytest.raises(JointVectorError, match=r"\(6,\)"):
        kinematics.tool_pose(bad)
    with pytest.raises(JointVectorError):
        kinematics.clik(np.eye(4), bad)


def test_bad_batch_is_rejected(kinematics):
    with pytest.raises(JointVectorError, match=r"\(\.\.\., 6\)"):
        kinematics.chain_poses_batch(np.zeros((4, 5)))


def _chain(*joints: pin.JointModel, parents: tuple[int, ...] | None = None) -> pin.Model:
    model = pin.Model()
    for k, joint in enumerate(joints):
        parent = k if parents is None else parents[k]
        model.addJoint(parent, joint, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1])), f"j{k}")
    model.addFrame(pin.Frame("tip", len(joints), pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model


def test_models_it_cannot_evaluate_are_rejected():
    with pytest.raises(RobotsError, match="JointModelPZ.*allowed"):
        ArmKinematics(_chain(pin.JointModelRZ(), pin.JointModelPZ()), "tip")
    with pytest.raises(RobotsError, match="serial chain"):
        ArmKinematics(_chain(pin.JointModelRZ(), pin.JointModelRY(), parents=(0, 0)), "tip")
    with pytest.raises(RobotsError, match="Available frames"):
        ArmKinematics(_chain(pin.JointModelRZ()), "flange")


def test_a_tiny_chain_with_other_axes_batches_like_pinocchio():
    kinematics = ArmKinematics(_chain(pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ()), "tip")
    q = np.random.default_rng(5).uniform(-3, 3, (10, 3))
    batch = kinematics.chain_poses_batch(q)
    for k in range(10):
        np.testing.assert_allclose(batch[k], kinematics.chain_poses(q[k]), atol=1e-12)
