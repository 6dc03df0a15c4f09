import mujoco
import numpy as np
import pytest

from robots import collision_shapes, mjcf, ur5e
from robots.errors import GripperForceError

BODIES = ("base_link", *ur5e.LINK_NAMES, "tool0", "gripper_link")
SITES = ("tool0", "grasp", "tcp")


def _set_arm_q(model, data, cell, q):
    for name, value in zip(cell.joint_names, q):
        data.qpos[model.joint(name).qposadr[0]] = value


def _pose(xpos, xmat) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = xmat.reshape(3, 3), xpos
    return T


def test_compiles_with_the_contract_names(mj_model):
    for arm in ("left", "right"):
        for joint in ur5e.JOINT_NAMES:
            assert mj_model.actuator(f"{arm}_{joint}").trntype == mujoco.mjtTrn.mjTRN_JOINT
        mj_model.joint(f"{arm}_finger_l"), mj_model.joint(f"{arm}_finger_r")
        gripper_actuator = mj_model.actuator(f"{arm}_gripper")
        np.testing.assert_allclose(gripper_actuator.forcerange, [-125.0, 125.0])
        np.testing.assert_allclose(gripper_actuator.ctrlrange, [0.0, 0.14])
        for site in ("tcp", "grasp"):
            mj_model.site(f"{arm}_{site}")
    mj_model.geom("table"), mj_model.geom("floor")
    assert mj_model.opt.timestep == pytest.approx(0.002)
    np.testing.assert_allclose(mj_model.actuator("left_wrist_3_joint").forcerange, [-28.0, 28.0])


def test_body_and_site_poses_equal_pinocchio(cell, mj_model):
    data = mujoco.MjData(mj_model)
    rng = np.random.default_rng(7)
    for q in rng.uniform(cell.q_min, cell.q_max, size=(10, 12)):
        _set_arm_q(mj_model, data, cell, q)
        mujoco.mj_kinematics(mj_model, data)
        for arm in ("left", "right"):
            for body in BODIES:
                b = mj_model.body(f"{arm}_{body}").id
                np.testing.assert_allclose(
                    _pose(data.xpos[b], data.xmat[b]), cell.frame_pose(f"{arm}_{body}", q), atol=1e-6
                )
            for site in SITES:
                s = mj_model.site(f"{arm}_{site}").id
                np.testing.assert_allclose(
                    _pose(data.site_xpos[s], data.site_xmat[s]), cell.frame_pose(f"{arm}_{site}", q), atol=1e-6
                )


def test_capsules_are_the_shared_constants(mj_model):
    for spec in collision_shapes.LINK_CAPSULES:
        geom = mj_model.geom(f"left_{spec.name}")
        assert geom.type == mujoco.mjtGeom.mjGEOM_CAPSULE
        radius, half_length = geom.size[:2]
        assert radius == pytest.approx(spec.radius)
        assert 2 * half_length == pytest.approx(np.linalg.norm(np.subtract(spec.p1, spec.p0)))


def _settle(model, data, cell, seconds, q_ctrl=None, width=0.14):
    q_ctrl = cell.q_home if q_ctrl is None else q_ctrl
    for name, value in zip(cell.joint_names, q_ctrl):
        data.ctrl[model.actuator(name).id] = value
    for arm in ("left", "right"):
        data.ctrl[model.actuator(f"{arm}_gripper").id] = width
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)


@pytest.mark.parametrize("gravcomp", ["1", "0"])
def test_servos_hold_home_under_gravity(cell, gravcomp):
    # With the controller's gravity compensation and without it (the servos alone).
    model = mujoco.MjModel.from_xml_string(cell.mjcf().replace('gravcomp="1"', f'gravcomp="{gravcomp}"'))
    data = mujoco.MjData(model)
    _set_arm_q(model, data, cell, cell.q_home)
    _settle(model, data, cell, 1.0)
    q = np.array([data.qpos[model.joint(n).qposadr[0]] for n in cell.joint_names])
    np.testing.assert_allclose(q, cell.q_home, atol=1e-6 if gravcomp == "1" else 5e-3)
    qd = np.array([data.qvel[model.joint(n).dofadr[0]] for n in cell.joint_names])
    assert np.abs(qd).max() < 1e-3
    assert data.ncon == 0


def test_servo_feedforward_tracks_a_moving_reference(cell, mj_model):
    data = mujoco.MjData(mj_model)
    _set_arm_q(mj_model, data, cell, cell.q_home)
    ids = [mj_model.actuator(n).id for n in cell.joint_names]
    adr = [mj_model.joint(n).qposadr[0] for n in cell.joint_names]
    errors = []
    for k in range(750):
        t = k * mj_model.opt.timestep
        q_ref = cell.q_home + 0.3 * np.sin(np.pi * t)
        qd_ref = np.full(12, 0.3 * np.pi * np.cos(np.pi * t))
        data.ctrl[ids] = np.concatenate(
            [mjcf.servo_ctrl(q_ref[:6], qd_ref[:6]), mjcf.servo_ctrl(q_ref[6:], qd_ref[6:])]
        )
        mujoco.mj_step(mj_model, data)
        errors.append(np.abs(data.qpos[adr] - q_ref).max())
    assert max(errors[100:]) < 0.01


def test_gripper_moves_both_fingers_to_the_commanded_width(cell, mj_model):
    data = mujoco.MjData(mj_model)
    _set_arm_q(mj_model, data, cell, cell.q_home)
    _settle(mj_model, data, cell, 0.5, width=0.09)
    left = data.qpos[mj_model.joint("left_finger_l").qposadr[0]]
    right = data.qpos[mj_model.joint("left_finger_r").qposadr[0]]
    assert left == pytest.approx(right, abs=1e-4)
    assert data.ten_length[mj_model.tendon("left_gripper_width").id] == pytest.approx(0.09, abs=1e-3)


def test_gripper_squeezes_an_object_with_the_force_limit(cell):
    T_tcp = cell.frame_pose("left_tcp", cell.q_home)
    box = f'<body name="box" pos="{T_tcp[0, 3]} {T_tcp[1, 3]} {T_tcp[2, 3]}"><freejoint/><geom type="box" size="0.04 0.04 0.04" mass="0.5"/></body>'
    model = mujoco.MjModel.from_xml_string(cell.mjcf(box))
    mjcf.set_grip_force(model, "left", 60.0)
    data = mujoco.MjData(model)
    _set_arm_q(model, data, cell, cell.q_home)
    for side in ("l", "r"):
        data.qpos[model.joint(f"left_finger_{side}").qposadr[0]] = 0.07
    _settle(model, data, cell, 1.0, width=0.0)
    force = data.actuator_force[model.actuator("left_gripper").id]
    assert force == pytest.approx(-60.0)
    width = data.ten_length[model.tendon("left_gripper_width").id]
    assert 0.078 < width < 0.0805  # stopped by the 0.08 m box
    z = data.xpos[model.body("box").id][2]
    assert z == pytest.approx(T_tcp[2, 3], abs=0.005)  # held against gravity


def test_grip_force_outside_the_range_is_rejected(mj_model):
    with pytest.raises(GripperForceError, match="10.0, 125.0"):
        mjcf.set_grip_force(mj_model, "left", 200.0)


def test_extra_worldbody_is_inserted(cell):
    xml = cell.mjcf('<body name="thing" pos="0 0 0.1"><freejoint/><geom type="sphere" size="0.05"/></body>')
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.body("thing").id > 0
    assert model.nq == 12 + 4 + 7
