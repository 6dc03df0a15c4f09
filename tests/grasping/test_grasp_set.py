"""GraspSet: validation, indexing, frames and control points against the single-grasp types."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasping.errors import InvalidGraspError
from grasping.grasp import Grasp, poses_to_control_points
from grasping.grasp_set import GraspSet
from robots import robotiq_2f140 as gripper


def _random_set(n: int, seed: int = 0) -> GraspSet:
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = rng.uniform(-0.5, 0.5, (n, 3))
    return GraspSet(poses, rng.uniform(0.0, gripper.MAX_OPENING, n))


def test_indexing_and_round_trip_through_grasps():
    grasps = _random_set(6)
    assert len(grasps) == 6
    assert len(grasps[2]) == 1 and np.allclose(grasps[2].poses[0], grasps.poses[2])
    mask = grasps.widths > np.median(grasps.widths)
    assert len(grasps[mask]) == mask.sum()
    back = GraspSet.from_grasps(grasps.to_grasps())
    assert np.allclose(back.poses, grasps.poses) and np.allclose(back.widths, grasps.widths)
    assert len(GraspSet.concatenate([grasps[:2], GraspSet.empty(), grasps[2:]])) == 6


def test_centres_and_control_points_match_single_grasps():
    grasps = _random_set(5, seed=1)
    singles = grasps.to_grasps()
    assert np.allclose(grasps.centers, [g.center for g in singles])
    assert np.allclose(grasps.control_points(), [g.control_points() for g in singles])
    assert np.allclose(grasps.control_points(), poses_to_control_points(grasps.poses, grasps.widths))


def test_transformed_moves_every_grasp():
    grasps = _random_set(4, seed=2)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 0.7).as_matrix()
    T[:3, 3] = (0.1, -0.2, 0.3)
    moved = grasps.transformed(T)
    for g, m in zip(grasps.to_grasps(), moved.to_grasps()):
        assert np.allclose(g.transformed(T).pose, m.pose)


@pytest.mark.parametrize(
    "poses, widths",
    [
        (np.tile(np.eye(4), (2, 1, 1)), np.array([0.05, 0.2])),  # width beyond the stroke
        (np.tile(np.eye(4), (2, 1, 1)), np.array([0.05])),  # count mismatch
        (np.tile(np.diag([1.0, 1.0, -1.0, 1.0]), (1, 1, 1)), np.array([0.05])),  # reflection
        (np.full((1, 4, 4), np.nan), np.array([0.05])),
        (np.eye(4), np.array([0.05])),  # not batched
    ],
)
def test_bad_input_raises(poses, widths):
    with pytest.raises(InvalidGraspError):
        GraspSet(poses, widths)


def test_single_grasp_type_still_validates():
    with pytest.raises(InvalidGraspError):
        Grasp(np.eye(4), 0.5)
