import fcl
import numpy as np
import pytest

from robots import collision_shapes as cs
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.errors import GripperWidthError
from robots.placed_shapes import arm_shape_poses
from tests.robots.published_dh import dh_fk


def _inside_capsule(point: np.ndarray, shape: cs.ArmShape, T_world_shape: np.ndarray) -> bool:
    p = np.linalg.inv(T_world_shape) @ np.append(point, 1.0)
    radius, length = shape.size
    z = np.clip(p[2], -length / 2, length / 2)
    return np.linalg.norm(p[:3] - [0.0, 0.0, z]) <= radius + 1e-9


def test_gripper_shapes_follow_the_width():
    closed = {s.name: s for s in cs.gripper_collision_shapes(0.0)}
    opened = {s.name: s for s in cs.gripper_collision_shapes(0.14)}
    assert closed.keys() == opened.keys()
    for finger, sign in (("left_finger", -1), ("right_finger", 1)):
        x_closed, x_open = closed[finger].T_frame_shape[0, 3], opened[finger].T_frame_shape[0, 3]
        assert sign * (x_open - x_closed) == pytest.approx(0.07)
        inner = sign * x_open - opened[finger].size[0]
        assert inner == pytest.approx(0.07)  # inner faces 0.14 apart
    np.testing.assert_allclose(closed["body"].T_frame_shape, opened["body"].T_frame_shape)


@pytest.mark.parametrize("width", [-0.01, 0.15, np.nan])
def test_width_outside_the_stroke_is_an_error(width):
    with pytest.raises(GripperWidthError, match="stroke"):
        cs.gripper_collision_shapes(width)
    with pytest.raises(GripperWidthError):
        arm_shape_poses(np.eye(4), np.zeros(6), width)


def test_width_at_the_limits_is_clamped():
    shapes = {s.name: s for s in cs.gripper_collision_shapes(0.14 + 1e-12)}
    assert shapes["right_finger"].T_frame_shape[0, 3] - shapes["right_finger"].size[0] == pytest.approx(0.07)


def test_every_shape_builds_an_fcl_geometry():
    for shape, T in arm_shape_poses(np.eye(4), np.zeros(6), 0.08):
        geometry = cs.to_fcl_geometry(shape)
        assert isinstance(geometry, fcl.Capsule if shape.kind == "capsule" else fcl.Box)
        obj = cs.to_fcl_object(shape, T)
        np.testing.assert_allclose(obj.getTranslation(), T[:3, 3])


def test_capsules_cover_the_kinematic_chain():
    # The joint centres and points along the upper arm and forearm lie inside the capsules.
    rng = np.random.default_rng(5)
    for q in rng.uniform(-np.pi, np.pi, size=(5, 6)):
        placed = [(s, T) for s, T in arm_shape_poses(np.eye(4), q, 0.1) if s.kind == "capsule"]
        frames = [np.eye(4)]
        for i in range(6):  # the DH frames, where the link dimensions are published
            frames.append(frames[-1] @ ur5e.DH.transform(i, q[i]))
        frames = frames[1:]
        points = [frames[i][:3, 3] for i in range(6)]
        T2, T3 = frames[1], frames[2]
        points += [(T2 @ [x, 0, 0.138, 1])[:3] for x in np.linspace(0, 0.425, 9)]
        points += [(T3 @ [x, 0, 0.007, 1])[:3] for x in np.linspace(0, 0.3922, 9)]
        for p in points:
            assert any(_inside_capsule(p, s, T) for s, T in placed), p


def test_published_link_radii():
    radius = {spec.name: spec.radius for spec in cs.LINK_CAPSULES}
    assert radius["shoulder"] >= 0.06 and radius["upper_arm"] >= 0.054 and radius["forearm"] >= 0.04
    assert min(radius[w] for w in ("wrist_1", "wrist_2", "wrist_3")) >= 0.045
    lengths = {s.name: s.size[1] for s in cs.arm_collision_shapes()}
    assert lengths["upper_arm"] == pytest.approx(0.425) and lengths["forearm"] == pytest.approx(0.3922)


def test_grasp_frame_shapes_sit_at_the_flange_offset():
    q = np.array([0.1, -1.2, 1.3, -1.0, -1.5, 0.4])
    placed = {s.name: T for s, T in arm_shape_poses(np.eye(4), q, 0.05)}
    T_grasp = dh_fk(q) @ gripper.T_FLANGE_GRASP
    body = gripper.body_box()
    np.testing.assert_allclose(placed["body"], T_grasp @ body.T_grasp_box, atol=1e-12)
    # The coupling starts at the flange.
    coupling = cs.coupling_box()
    assert (gripper.T_FLANGE_GRASP @ coupling.T_grasp_box)[2, 3] - coupling.half_extents[2] == pytest.approx(0.0)


def test_table_box_top_is_at_zero(cell):
    half, T = cs.table_box(cell.config)
    assert T[2, 3] + half[2] == pytest.approx(0.0)
    np.testing.assert_allclose(2 * half[:2], cell.config.table.size)
