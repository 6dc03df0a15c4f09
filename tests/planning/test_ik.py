"""Closed-form UR5e IK polished by Pinocchio: round trips through the arm's kinematic model."""

import numpy as np
import pytest

from planning import UnreachableError, ik
from robots import robotiq_2f140 as gripper
from robots import ur5e
from robots.arm_kinematics import ur5e_kinematics

fk = ur5e_kinematics().tool_pose
fk_batch = ur5e_kinematics().tool_poses_batch


def random_configurations(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    q[:, 4] = np.where(np.abs(np.sin(q[:, 4])) < 0.05, 0.5, q[:, 4])  # keep off the wrist singularity
    return q


def test_every_solution_reaches_the_pose_and_the_original_is_among_them():
    for q in random_configurations(40, seed=1):
        T = fk(q)
        sols = ik.solve(T, q_ref=q)
        assert len(sols) >= 1
        for s in sols:
            assert np.all(s >= ur5e.Q_MIN) and np.all(s <= ur5e.Q_MAX)
            err = np.linalg.norm(ik.pose_error(T, fk(s)))
            assert err < 1e-9
        # nearest first: the configuration the pose came from
        assert np.allclose(sols[0], q, atol=1e-7)


def test_branches_are_distinct_and_duplicates_stay_within_limits():
    q = np.array([0.3, -1.2, 1.4, -0.5, 1.1, 0.4])
    batch = ik.solve_batch(fk(q))
    branches = batch.q[0][batch.valid[0]]
    assert len(branches) == 8  # a generic pose: all 8 closed-form branches exist
    gaps = np.abs(ik._wrap(branches[:, None] - branches[None])).max(-1) + np.eye(8)
    assert gaps.min() > 1e-3
    everything = ik.solve(fk(q))
    assert len(everything) > 8  # +-2 pi copies of the +-2 pi joints
    assert np.all(np.abs(everything[:, 2]) <= np.pi)  # the elbow has no copies


def test_batched_equals_unbatched():
    qs = random_configurations(10, seed=2)
    T = fk_batch(qs)
    batch = ik.solve_batch(T)
    for k in range(len(qs)):
        one = ik.solve_batch(T[k])
        assert np.array_equal(one.valid[0], batch.valid[k])
        assert np.allclose(one.q[0][one.valid[0]], batch.q[k][batch.valid[k]])


def test_grasp_frame_ik_uses_the_flange_offset():
    q = np.array([2.8, -1.5, 1.6, -1.6, -1.57, 0.2])
    T_base_grasp = fk(q) @ gripper.T_FLANGE_GRASP
    sols = ik.solve_grasp(T_base_grasp, q_ref=q)
    assert np.allclose(fk(sols[0]) @ gripper.T_FLANGE_GRASP, T_base_grasp, atol=1e-9)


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
    Tq = fk_batch(q)
    Tt = np.repeat(T[:, None], 8, axis=1)[batch.valid]
    assert np.abs(Tq - Tt).max() < 1e-9


def test_every_branch_of_many_random_configurations_round_trips():
    qs = random_configurations(300, seed=4)
    T = fk_batch(qs)
    batch = ik.solve_batch(T)
    assert batch.valid.sum(axis=1).min() >= 1
    # Generic poses have all 8 branches (some leave the elbow's +-pi limit).
    assert (batch.valid.sum(axis=1) == 8).mean() > 0.5
    reached = fk_batch(batch.q[batch.valid])
    target = np.repeat(T[:, None], 8, axis=1)[batch.valid]
    assert np.abs(reached - target).max() < 1e-9
    # Each configuration is one of its pose's branches.
    gaps = np.abs(ik._wrap(batch.q - qs[:, None])).max(axis=-1)
    assert np.all(np.where(batch.valid, gaps, np.inf).min(axis=1) < 1e-7)


def test_the_closed_form_alone_reaches_generic_poses_on_every_branch_it_finds():
    qs = random_configurations(300, seed=5)
    T = fk_batch(qs)
    quick = ik.solve_batch(T, verify=False)  # no forward-kinematics check, no polish
    assert (quick.valid.sum(axis=1) >= 4).mean() > 0.9
    reached = fk_batch(quick.q[quick.valid])
    assert np.abs(reached - np.repeat(T[:, None], 8, axis=1)[quick.valid]).max() < 1e-9


def test_near_the_wrist_singularity_pinocchio_polishes_the_branches():
    qs = random_configurations(40, seed=5)
    qs[:, 4] = np.random.default_rng(6).uniform(-1e-7, 1e-7, 40)  # wrist 2 nearly straight
    T = fk_batch(qs)
    batch = ik.solve_batch(T)
    assert batch.valid.any(axis=1).all()
    assert batch.error[batch.valid].max() < 1e-9
    reached = fk_batch(batch.q[batch.valid])
    assert np.abs(reached - np.repeat(T[:, None], 8, axis=1)[batch.valid]).max() < 1e-9
