"""The FCL collision world: table, arms, grippers, object voxels, allowed contacts."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planning import PlanningError
from planning.collision_world import FINGERS_ON_OBJECT, NOTHING_ALLOWED, CollisionWorld, voxelize
from planning.example_scenes import grasp_pose
from planning.ik import solve_grasp
from planning.segment_geometry import segment_distances, segments_clear_of
from robots import robotiq_2f140 as gripper

OPEN = np.array([gripper.MAX_OPENING, gripper.MAX_OPENING])


def arm_q(cell, arm: str, T_world_grasp: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    T_base = np.linalg.inv(cell.config.arm(arm).T_world_base) @ T_world_grasp
    return solve_grasp(T_base, q_ref=q_ref)[0]


def test_home_is_free_and_a_tool_in_the_table_is_not(cell, q_home):
    world = CollisionWorld(cell.config)
    assert not world.check(q_home, OPEN).collides
    T = grasp_pose([0.0, 0.3, -0.02], [0, 0, -1], [1, 0, 0])  # fingers 2 cm into the table
    q = q_home.copy()
    q[:6] = arm_q(cell, "left", T, q_home[:6])
    report = world.check(q, OPEN)
    assert report.collides
    assert any(b == "table" and a.startswith("left_gripper") for a, b in report.pairs)


def test_grippers_in_each_other_are_named(cell, q_home):
    world = CollisionWorld(cell.config)
    down_l = grasp_pose([0.0, 0.02, 0.3], [0, 0, -1], [1, 0, 0])
    down_r = grasp_pose([0.0, -0.02, 0.3], [0, 0, -1], [1, 0, 0])
    q = np.concatenate([arm_q(cell, "left", down_l, q_home[:6]), arm_q(cell, "right", down_r, q_home[6:])])
    report = world.check(q, OPEN, first_only=True)
    assert report.collides
    assert report.reason().startswith("grippers collide with each other")
    # Each arm on its own is free: the contact is between the two.
    for arm in ("left", "right"):
        assert not world.check_batch(q[None], OPEN, arms=(arm,))[0].collides


def test_object_voxels_and_the_fingers_allowed_set(cell, q_home, box_points):
    world = CollisionWorld(cell.config, box_points, voxel_size=0.025)
    assert len(world.object_centres) > 100
    # Left fingers straddling the +y end of the box: fingers touch, nothing else does.
    T = grasp_pose([0.0, 0.25, 0.15], [0, -1, 0], [1, 0, 0])
    q = q_home.copy()
    q[:6] = arm_q(cell, "left", T, q_home[:6])
    widths = np.array([0.10, gripper.MAX_OPENING])  # closed onto the 0.1 m panel
    strict = world.check(q, widths, NOTHING_ALLOWED)
    assert strict.collides and all(b == "object" for _, b in strict.pairs)
    assert not world.check(q, widths, FINGERS_ON_OBJECT).collides
    # The same pose 6 cm deeper puts the gripper body into the object: not allowed.
    T_deep = T.copy()
    T_deep[1, 3] -= 0.06
    q[:6] = arm_q(cell, "left", T_deep, q[:6])
    deep = world.check(q, widths, FINGERS_ON_OBJECT)
    assert deep.collides and all(b == "object" for _, b in deep.pairs)
    assert not any("finger" in a or "knuckle" in a for a, _ in deep.pairs)  # those are allowed
    # Carried 0.5 m up, the object no longer overlaps where the gripper is.
    assert not world.check(q, widths, FINGERS_ON_OBJECT, object_offset=np.array([0, 0, 0.5])).collides


def test_batched_check_equals_single_checks(cell, q_home, box_points):
    world = CollisionWorld(cell.config, box_points)
    rng = np.random.default_rng(0)
    Q = q_home + rng.normal(0.0, 0.8, (40, 12))
    batch = world.check_batch(Q, OPEN, first_only=False)
    single = [world.check(q, OPEN) for q in Q]
    assert [b.collides for b in batch] == [s.collides for s in single]
    assert any(b.collides for b in batch) and not all(b.collides for b in batch)
    first = world.first_collision(Q, OPEN)
    assert first is not None and first[0] == [s.collides for s in single].index(True)


def test_voxelize_and_bad_input():
    pts = np.array([[0.001, 0.001, 0.001], [0.002, 0.002, 0.002], [0.5, 0.5, 0.5], [np.nan, 0, 0]])
    centres = voxelize(pts, 0.025)
    assert centres.shape == (2, 3)
    with pytest.raises(PlanningError, match="shape"):
        voxelize(np.zeros((4, 2)), 0.025)
    with pytest.raises(PlanningError, match="voxel_size"):
        CollisionWorld(None, None, voxel_size=0.0)


def test_voxel_centres_are_each_voxels_mean_in_the_order_of_its_indices_even_for_a_cloud_spanning_too_many():
    rng = np.random.default_rng(3)
    for pts in (rng.normal(0.4, 0.2, (5000, 3)), np.array([[0.0, 0.0, 0.0], [1e12, 1e12, 1e12], [1e12, 0.0, 0.01]])):
        keys = np.floor(pts / 0.025).astype(np.int64)
        rows, inverse = np.unique(keys, axis=0, return_inverse=True)  # sorted by (x, y, z) index
        means = np.stack([pts[inverse.reshape(-1) == k].mean(axis=0) for k in range(len(rows))])
        np.testing.assert_allclose(voxelize(pts, 0.025), means, rtol=1e-12, atol=1e-12)


def test_segments_clear_of_a_cloud_agree_with_the_distance_to_every_point():
    rng = np.random.default_rng(4)
    points = rng.uniform(-0.3, 0.3, (400, 3))
    p0 = rng.uniform(-0.6, 0.6, (300, 3))
    p1 = p0 + rng.normal(0.0, 0.15, (300, 3))
    clearance = rng.uniform(0.01, 0.1, 300)
    clear = segments_clear_of(cKDTree(points), p0, p1, clearance)
    s = np.linspace(0.0, 1.0, 200)
    along = p0[:, None] + s[None, :, None] * (p1 - p0)[:, None]  # (300, 200, 3)
    nearest = np.linalg.norm(along[:, :, None] - points[None, None], axis=-1).min(axis=(1, 2))
    assert not np.any(clear & (nearest <= clearance))  # clear is always right
    assert np.all(clear[nearest > clearance + 0.02])  # and found wherever the sampling resolves it
    assert clear.any() and not clear.all()


def test_segment_distance_matches_brute_force_including_degenerate_segments():
    rng = np.random.default_rng(0)
    a0, a1, b0, b1 = (rng.normal(size=(300, 3)) for _ in range(4))
    b1[:40] = b0[:40]  # second segment a point
    a1[40:80] = a0[40:80]  # first segment a point
    a1[80:120] = a0[80:120] + 0.5 * (b1[80:120] - b0[80:120])  # parallel
    s = np.linspace(0.0, 1.0, 400)
    A = a0[:, None] + s[None, :, None] * (a1 - a0)[:, None]
    B = b0[:, None] + s[None, :, None] * (b1 - b0)[:, None]
    brute = np.linalg.norm(A[:, :, None] - B[:, None], axis=-1).min(axis=(1, 2))
    d = segment_distances(a0, a1, b0, b1)
    assert np.all(d <= brute + 1e-12)  # never more than the true distance
    assert np.all(brute - d < 5e-3)  # and as close as the sampling resolves
