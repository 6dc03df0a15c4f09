import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robots import collision_shapes, ur5e, urdf
from robots import robotiq_2f140 as gripper
from robots.cell_config import rpy_to_matrix
from tests.robots.published_dh import dh_fk


def test_cell_tool0_through_pinocchio_is_the_published_dh_chain(cell):
    model, data = cell.pinocchio_model, cell.pinocchio_data
    rng = np.random.default_rng(3)
    for q in rng.uniform(np.tile(ur5e.Q_MIN, 2), np.tile(ur5e.Q_MAX, 2), size=(20, 12)):
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for k, arm in enumerate(("left", "right")):
            T_world_base = cell.config.arm(arm).T_world_base
            q_arm = q[6 * k : 6 * k + 6]
            T_fk = T_world_base @ dh_fk(q_arm)
            np.testing.assert_allclose(data.oMf[model.getFrameId(f"{arm}_tool0")].homogeneous, T_fk, atol=1e-9)
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"{arm}_grasp")].homogeneous, T_fk @ gripper.T_FLANGE_GRASP, atol=1e-9
            )
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"{arm}_tcp")].homogeneous, T_fk @ gripper.T_FLANGE_TCP, atol=1e-9
            )
            np.testing.assert_allclose(
                data.oMf[model.getFrameId(f"{arm}_base_link")].homogeneous, T_world_base, atol=1e-12
            )


def test_single_arm_urdf_matches_dh_frames():
    model = pin.buildModelFromXML(urdf.arm_urdf(prefix="a_"))
    data = model.createData()
    assert model.nq == 6
    assert tuple(model.names[1:]) == tuple(f"a_{n}" for n in ur5e.JOINT_NAMES)
    q = np.array([0.4, -1.3, 2.0, -0.3, 1.1, -2.5])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    np.testing.assert_allclose(data.oMf[model.getFrameId("a_tool0")].homogeneous, dh_fk(q), atol=1e-9)
    # Link i's frame is DH frame i-1 turned by q_i; DH frame i is that times F_i.
    T_dh = np.eye(4)
    for i, link in enumerate(ur5e.LINK_NAMES):
        T_dh = T_dh @ ur5e.DH.transform(i, q[i])
        T_link = data.oMf[model.getFrameId(f"a_{link}")].homogeneous
        np.testing.assert_allclose(T_link @ collision_shapes.T_link_dh(i + 1), T_dh, atol=1e-9)


def test_limits_and_masses_in_the_model(cell):
    model = cell.pinocchio_model
    np.testing.assert_allclose(model.lowerPositionLimit, np.tile(ur5e.Q_MIN, 2))
    np.testing.assert_allclose(model.upperPositionLimit, np.tile(ur5e.Q_MAX, 2))
    np.testing.assert_allclose(model.velocityLimit, np.tile(ur5e.QD_MAX, 2))
    np.testing.assert_allclose(model.effortLimit, np.tile(ur5e.TAU_MAX, 2))
    # Moving mass per arm: the six links plus the gripper (the base is fixed to the world).
    expected = 2 * (ur5e.LINK_MASSES.sum() + gripper.MASS)
    assert pin.computeTotalMass(model) == pytest.approx(expected)
    for inertia in model.inertias[1:]:
        eig = np.linalg.eigvalsh(inertia.inertia)
        assert np.all(eig > 0) and eig.max() <= eig[:2].sum() + 1e-12  # physical (triangle inequality)


def test_urdf_collision_geometry_loads_in_pinocchio_and_mujoco(cell):
    geom = cell.geometry_model()
    names = [g.name.rsplit("_", 1)[0] for g in geom.geometryObjects]
    # Each capsule is a cylinder and two spheres; the gripper is its boxes; the table one box.
    for arm in ("left", "right"):
        assert names.count(f"{arm}_upper_arm_link") == 3
        assert names.count(f"{arm}_forearm_link") == 6  # elbow and forearm capsules
        assert names.count(f"{arm}_gripper_link") == len(collision_shapes.gripper_boxes(0.1))
    assert names.count("table") == 1
    model = mujoco.MjModel.from_xml_string(cell.urdf)
    assert model.njnt == 12


def test_rpy_round_trip():
    rng = np.random.default_rng(4)
    for rpy in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3)):
        np.testing.assert_allclose(
            rpy_to_matrix(urdf.matrix_to_rpy(rpy_to_matrix(rpy))), rpy_to_matrix(rpy), atol=1e-12
        )
    R = rpy_to_matrix(np.array([0.3, np.pi / 2, 0.0]))  # gimbal lock
    np.testing.assert_allclose(rpy_to_matrix(urdf.matrix_to_rpy(R)), R, atol=1e-9)
