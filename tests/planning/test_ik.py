"""Closed-form UR5e IK: round trips through the published DH forward kinematics."""

import numpy as np
import pytest

from planning import UnreachableError, ik
from robots import robotiq_2f140 as gripper
from robots import ur5e


def random_configurations(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    q[:, 4] = np.where(np.abs(np.sin(q[:, 4])) < 0.05, 0.5, q[:, 4])  # keep off the wrist singularity
    return q


def test_every_solution_reaches_the_pose_and_the_original_is_among_them():
    for q in random_configurations(40, seed=1):
        T = ur5e.forward_kinematics(q)
        sols = ik.solve(T, q_ref=q)
        assert len(sols) >= 1
        for s in sols:
            assert np.all(s >= ur5e.Q_MIN) and np.all(s <= ur5e.Q_MAX)
            err = np.linalg.norm(ik.pose_error(T, ur5e.forward_kinematics(s)))
            assert err < 1e-9
        # nearest first: the configuration the pose came from
        assert np.allclose(sols[0], q, atol=1e-7)


def test_branches_are_distinct_and_duplicates_stay_within_limits():
    q = np.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.4])
    batch = ik.solve_batch(ur5e.forward_kinematics(q))
    branches = batch.q[0][batch.valid[0]]
    assert len(branches) == 8  # a generic pose: all 8 closed-form branches exist
    gaps = np.abs(ik._wrap(branches[:, None] - branches[None])).max(-1) + np.eye(8)
    assert gaps.min() > 1e-3
    everything = ik.solve(ur5e.forward_kinematics(q))
    assert len(everything) > 8  # +-2 pi copies of the +-2 pi joints
    assert np.all(np.abs(everything[:, 2]) <= np.pi)  # the elbow has no copies


def test_batched_equals_unbatched():
    qs = random_configurations(10, seed=2)
    T = ur5e.forward_kinematics_batch(qs)
    batch = ik.solve_batch(T)
    for k in range(len(qs)):
        one = ik.solve_batch(T[k])
        assert np.array_equal(one.valid[0], batch.valid[k])
        assert np.allclose(one.q[0][one.valid[0]], batch.q[k][batch.valid[k]])


def test_grasp_frame_ik_uses_the_flange_offset():
    q = np.array([2.8, -1.5, 1.6, -1.6, -1.57, 0.2])
    T_base_grasp = ur5e.forward_kinematics(q) @ gripper.T_FLANGE_GRASP
    sols = ik.solve_grasp(T_base_grasp, q_ref=q)
    assert np.allclose(ur5e.forward_kinematics(sols[0]) @ gripper.T_FLANGE_GRASP, T_base_grasp, atol=1e-9)


def test_unreachable_pose_raises_with_the_distance():
    T = np.eye(4)
    T[:3, 3] = [1.5, 0.3, 0.4]
    with pytest.raises(UnreachableError, match="no UR5e IK solution.*from the shoulder"):
        ik.solve(T)


def test_reports_unreachable_among_random_poses():
    rng = np.random.default_rng(3)
    positions = rng.uniform(-1.4, 1.4, (200, 3))
    T = np.repeat(np.eye(4)[None], 200, axis=0)
    T[:, :3, 3] = positions
    batch = ik.solve_batch(T)
    reachable = batch.valid.any(axis=1)
    dist = np.linalg.norm(positions - [0, 0, ur5e.DH_D[0]], axis=1)
    # Far beyond the reach nothing is found; whatever is found round-trips.
    assert not reachable[dist > 1.0].any()
    assert reachable.any()
    q = batch.q[batch.valid]
    Tq = ik.fk_batch(q)
    Tt = np.repeat(T[:, None], 8, axis=1)[batch.valid]
    assert np.abs(Tq - Tt).max() < 1e-9


def test_jacobian_matches_finite_differences():
    q = np.array([0.4, -1.0, 1.2, -0.7, 0.9, 0.3])
    J, T = ik.jacobian_batch(q)
    eps = 1e-6
    for j in range(6):
        dq = np.zeros(6)
        dq[j] = eps
        twist = ik.pose_error(ik.fk_batch(q + dq), T) / eps
        assert np.allclose(twist, J[:, j], atol=1e-5)
