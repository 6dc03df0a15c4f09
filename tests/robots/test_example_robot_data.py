"""Our arm builder against an independent description: example-robot-data's UR5.

`urdf.arm_urdf` fed the UR5's published DH table (not the UR5e's) must reproduce the
forward kinematics of the UR5 that example-robot-data ships (ROS-Industrial's
`ur_description`, written with its own joint origins and axes, base frame `base`).
A mistake in how the builder splits DH steps into joint origins shows up here.
"""

from importlib.metadata import PackageNotFoundError, distribution

import numpy as np
import pinocchio as pin
import pytest

from robots import ur5e, urdf
from robots.arm_kinematics import ArmKinematics
from tests.robots.published_dh import UR5, dh_fk

_UR5_URDF = "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


@pytest.fixture(scope="module")
def reference() -> pin.Model:
    try:
        path = distribution("example-robot-data").locate_file(_UR5_URDF)
    except PackageNotFoundError:
        pytest.skip("example-robot-data (a dev dependency) is not installed")
    return pin.buildModelFromUrdf(str(path))


@pytest.fixture(scope="module")
def ours() -> ArmKinematics:
    table = ur5e.DHParameters(*(np.array(UR5[key]) for key in ("d", "a", "alpha")))
    return ArmKinematics.from_urdf(urdf.arm_urdf(dh=table))


def test_our_builder_with_the_ur5_table_reproduces_example_robot_data(reference, ours):
    data = reference.createData()
    base, tool0 = reference.getFrameId("base"), reference.getFrameId("tool0")
    assert [reference.names[j] for j in range(1, 7)] == list(ur5e.JOINT_NAMES)
    for q in np.random.default_rng(7).uniform(-2 * np.pi, 2 * np.pi, (100, 6)):
        pin.framesForwardKinematics(reference, data, q)
        T_base_tool0 = data.oMf[base].actInv(data.oMf[tool0]).homogeneous
        np.testing.assert_allclose(ours.tool_pose(q), T_base_tool0, atol=1e-9)
        np.testing.assert_allclose(ours.tool_pose(q), dh_fk(q, UR5), atol=1e-12)


def test_the_batched_evaluator_reads_its_joint_axes(reference):
    # example-robot-data's UR5 turns its joints about y as well as z.
    kinematics = ArmKinematics(reference, "tool0")
    assert {joint.shortname() for joint in reference.joints[1:]} == {"JointModelRY", "JointModelRZ"}
    q = np.random.default_rng(8).uniform(-np.pi, np.pi, (20, 6))
    batch = kinematics.chain_poses_batch(q)
    for k in range(20):
        np.testing.assert_allclose(batch[k], kinematics.chain_poses(q[k]), atol=1e-12)
