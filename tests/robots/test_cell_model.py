import itertools
from importlib import resources

import fcl
import numpy as np
import pytest

import robots
from robots import robotiq_2f140 as gripper
from robots.errors import JointVectorError, RobotsError
from tests.robots.published_dh import dh_fk


def test_load_cell_builds_the_contract(cell):
    model = cell.pinocchio_model
    assert model.nq == 12
    assert tuple(model.names[1:]) == cell.joint_names
    assert cell.joint_names[0] == "left_shoulder_pan_joint" and cell.joint_names[6] == "right_shoulder_pan_joint"
    for arm in ("left", "right"):
        for frame in ("base_link", "tool0", "grasp", "tcp"):
            assert model.existFrame(f"{arm}_{frame}")
    assert "<robot" in cell.urdf and "left_tool0" in cell.urdf


def test_tool_poses_agree_with_pinocchio(cell):
    q = np.random.default_rng(6).uniform(-3, 3, 12)
    left, right = cell.tool_poses(q)
    np.testing.assert_allclose(left, cell.frame_pose("left_tool0", q), atol=1e-9)
    np.testing.assert_allclose(right, cell.frame_pose("right_tool0", q), atol=1e-9)
    _gl, gr = cell.grasp_poses(q)
    np.testing.assert_allclose(gr, cell.frame_pose("right_grasp", q), atol=1e-9)


def test_bad_inputs(cell):
    with pytest.raises(JointVectorError, match="12"):
        cell.tool_poses(np.zeros(6))
    with pytest.raises(RobotsError, match="Available frames"):
        cell.frame_pose("left_hand", np.zeros(12))
    with pytest.raises(RobotsError, match="Available arms"):
        cell.arm_slice("middle")


def test_home_is_collision_free_and_above_the_table(cell):
    q = cell.q_home
    assert cell.collisions(q, margin=0.05) == []
    for arm in ("left", "right"):
        for shape in cell.arm_shapes(arm, q[cell.arm_slice(arm)], gripper.MAX_OPENING):
            d = fcl.distance(shape.fcl_object, cell.table_object, fcl.DistanceRequest(), fcl.DistanceResult())
            if shape.shape.frame != "base":
                assert d > 0.05, shape.name
        T_tcp = cell.frame_pose(f"{arm}_tcp", q)
        assert T_tcp[2, 3] > 0.3
        assert T_tcp[:3, 2] @ [0, 0, -1] > 0.999  # tool points down


def test_home_grippers_stay_out_of_the_workspace(cell):
    for arm in ("left", "right"):
        for shape in cell.arm_shapes(arm, cell.config.arm(arm).home, gripper.MAX_OPENING):
            if shape.shape.frame != "grasp":
                continue
            corners = [
                shape.T_world_shape @ np.append(np.array(c) * shape.shape.size, 1.0)
                for c in itertools.product((-1, 1), repeat=3)
            ]
            assert not cell.config.workspace.contains(np.array(corners)[:, :3]).any(), shape.name


def test_collisions_are_found(cell):
    q = cell.q_home.copy()
    # Left arm: shoulder lift down into the table.
    q[1] = 0.3
    hits = cell.collisions(q)
    assert any(b == "table" and a.startswith("left_") for a, b in hits)
    # Both arms swung toward each other.
    q = cell.q_home.copy()
    q[0], q[6] = np.pi - 1.2, np.pi + 1.2
    q[1] = q[7] = -0.6
    q[2] = q[8] = 0.2
    hits = cell.collisions(q)
    assert any(a.startswith("left_") and b.startswith("right_") for a, b in hits)


def test_collision_objects_cover_every_shape(cell):
    shapes = cell.collision_objects(cell.q_home)
    names = [s.name for s in shapes]
    assert names[-1] == "table" and len(set(names)) == len(names)
    assert sum(n.startswith("left_") for n in names) == len(robots.collision_shapes.LINK_CAPSULES) + 6


def test_load_cell_path(tmp_path):
    text = resources.files("robots.data").joinpath("default_cell.toml").read_text()
    path = tmp_path / "cell.toml"
    path.write_text(text.replace("base_xyz = [-0.55, 0.40, 0.0]", "base_xyz = [-0.60, 0.45, 0.0]"))
    model = robots.load_cell(path)
    np.testing.assert_allclose(model.frame_pose("left_base_link", np.zeros(12))[:3, 3], [-0.60, 0.45, 0.0])
    T_world_base = model.config.arm("left").T_world_base
    np.testing.assert_allclose(model.tool_poses(np.zeros(12))[0], T_world_base @ dh_fk(np.zeros(6)), atol=1e-12)


def test_home_has_no_self_collision(cell):
    # The wrist and gripper stay clear of the base, shoulder and upper arm.
    for arm in ("left", "right"):
        shapes = cell.arm_shapes(arm, cell.config.arm(arm).home, gripper.MAX_OPENING)
        near = [s for s in shapes if s.shape.frame in ("base", 1, 2)]
        far = [s for s in shapes if s.shape.frame in (4, 5, 6, "grasp")]
        for a in near:
            for b in far:
                d = fcl.distance(a.fcl_object, b.fcl_object, fcl.DistanceRequest(), fcl.DistanceResult())
                assert d > 0.02, (a.name, b.name, d)
